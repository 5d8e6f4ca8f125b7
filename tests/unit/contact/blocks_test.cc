// The compliance blocks the solve keeps (blocks.h) against the bank's own, read through ContactModel::block (the
// bank's binary search, not the slots' index): the dense C_SS that Slots assembles as slots come and go (the last
// slot moving into a freed one, index buffers recycled), and the near nodes' displacements, lazily filled rows of
// blocks that must follow the slots' moves.
#include "blocks.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <random>
#include <vector>

#include "contact_fixture.h"

namespace tensorhap::rt::detail {
namespace {

using testing::Block;
using M3 = Eigen::Matrix3d;
using RowMajor3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

Block& block() {
  static Block b("contact_blocks");
  return b;
}

// The touchable stored nodes (those with a candidate), shuffled.
std::vector<std::uint32_t> touchable(const ContactModel& m, std::uint64_t seed) {
  std::vector<std::uint32_t> v;
  for (std::uint32_t k = 0; k < m.num_stored(); ++k)
    if (m.candidate(k) >= 0) v.push_back(k);
  std::mt19937_64 rng(seed);
  std::shuffle(v.begin(), v.end(), rng);
  return v;
}

M3 bank_block(const ContactModel& m, std::uint32_t k, std::uint32_t c) {
  M3 out;
  m.block(k, c, &out);
  return out;
}

M3 css_block(const Slots& s, int a, int b) {
  M3 out;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) out(i, j) = s.css[(3 * a + i) * Slots::kLd + 3 * b + j];
  return out;
}

// What C_SS must hold: C_nn on the diagonal; off it, the bank's block of the later-acquired slot's node against the
// earlier one's candidate, and its transpose in the mirrored place (gen orders acquisitions).
M3 expected_block(const ContactModel& m, const Slots& s, int a, int b) {
  const auto ai = static_cast<std::size_t>(a), bi = static_cast<std::size_t>(b);
  if (a == b) return Eigen::Map<const RowMajor3>(m.bank().candidates()[s.cand[ai]].c_nn);
  if (s.gen[ai] > s.gen[bi]) return bank_block(m, s.node[ai], s.cand[bi]);
  return bank_block(m, s.node[bi], s.cand[ai]).transpose();
}

// Checks every slot's bookkeeping and the whole of C_SS (bitwise: the blocks are copies).
void check_slots(const ContactModel& m, const Slots& s, const char* what) {
  ASSERT_GE(s.num, 0);
  for (int a = 0; a < s.num; ++a) {
    const auto ai = static_cast<std::size_t>(a);
    ASSERT_EQ(s.of_node(s.node[ai]), a) << what << ": slot " << a;
    ASSERT_EQ(static_cast<std::int32_t>(s.cand[ai]), m.candidate(s.node[ai])) << what << ": slot " << a;
    ASSERT_EQ(s.sqrt_norm[ai], std::sqrt(m.bank().candidates()[s.cand[ai]].c_nn_norm)) << what;
    for (int b = 0; b < s.num; ++b) {
      const M3 got = css_block(s, a, b), ref = expected_block(m, s, a, b);
      ASSERT_TRUE(got == ref) << what << ": C_SS block (" << a << ", " << b << ") of " << s.num << "\n"
                              << got << "\nexpected\n"
                              << ref;
    }
  }
  int held = 0;
  for (std::uint32_t k = 0; k < m.num_stored(); ++k)
    if (s.of_node(k) >= 0) {
      ++held;
      ASSERT_LT(s.of_node(k), s.num) << what << ": node " << k;
      ASSERT_EQ(s.node[static_cast<std::size_t>(s.of_node(k))], k) << what;
    }
  ASSERT_EQ(held, s.num) << what << ": of_node lists nodes that have no slot";
}

TEST(Slots, AcquireAssemblesTheBanksBlocks) {
  const ContactModel& m = *block().contact;
  const std::vector<std::uint32_t> nodes = touchable(m, 31);
  ASSERT_GE(nodes.size(), static_cast<std::size_t>(kMaxSlots) + 1) << "the fixture has too few touchable nodes";
  std::printf("%zu stored nodes, %zu touchable, %zu triangles\n", m.num_stored(), nodes.size(), m.num_triangles());
  auto slots = std::make_unique<Slots>(m);
  double reads = 0, expect_reads = 0;
  for (int i = 0; i < 40; ++i) {
    const int s = slots->acquire(nodes[static_cast<std::size_t>(i)], &reads);
    ASSERT_EQ(s, i);
    EXPECT_EQ(slots->refs[static_cast<std::size_t>(s)], 0);
    expect_reads += i;  // one bank block per slot already there
    EXPECT_EQ(reads, expect_reads);
  }
  // A node that has a slot gets it back, reading nothing.
  EXPECT_EQ(slots->acquire(nodes[7], &reads), 7);
  EXPECT_EQ(reads, expect_reads);
  EXPECT_EQ(slots->num, 40);
  check_slots(m, *slots, "after 40 acquires");
  // The copy is of the right blocks: C_SS is symmetric up to the bank's own asymmetry (Maxwell-Betti: the bank's
  // C(k, n) and C(n, k)^T are two solves), and C_nn is the bank's own block of each candidate's node.
  double asym = 0, scale = 0;
  for (int a = 0; a < slots->num; ++a) {
    const auto ai = static_cast<std::size_t>(a);
    const M3 own = bank_block(m, slots->node[ai], slots->cand[ai]);
    EXPECT_LT((css_block(*slots, a, a) - own).norm(), 1e-12 * own.norm()) << "slot " << a;
    for (int b = 0; b < a; ++b) {
      const auto bi = static_cast<std::size_t>(b);
      const M3 direct = bank_block(m, slots->node[bi], slots->cand[ai]);  // C(node b, cand a): not what was copied
      asym = std::max(asym, (css_block(*slots, b, a) - direct).norm());
      scale = std::max(scale, direct.norm());
    }
  }
  EXPECT_GT(scale, 0);
  EXPECT_LT(asym, 1e-6 * scale) << "C(b, a) against C(a, b)^T";
  std::printf("largest off-diagonal block %.3g m/N, largest asymmetry %.3g\n", scale, asym);
}

TEST(Slots, BlockReadsTheCandidatesIndex) {
  // Slots::block(s, k) = C(k, candidate of s) for every stored node k, including the pruned (false, zero).
  const ContactModel& m = *block().contact;
  const std::vector<std::uint32_t> nodes = touchable(m, 32);
  auto slots = std::make_unique<Slots>(m);
  double reads = 0;
  for (int i = 0; i < 8; ++i) slots->acquire(nodes[static_cast<std::size_t>(i)], &reads);
  int kept = 0, pruned = 0;
  for (int s = 0; s < slots->num; ++s)
    for (std::uint32_t k = 0; k < m.num_stored(); ++k) {
      double out[9];
      std::fill(out, out + 9, 1.0);
      const bool got = slots->block(s, k, out);
      M3 ref;
      const bool has = m.block(k, slots->cand[static_cast<std::size_t>(s)], &ref);
      ASSERT_EQ(got, has) << "slot " << s << " node " << k;
      const M3 got_m = Eigen::Map<const RowMajor3>(out);
      ASSERT_TRUE(got_m == ref) << "slot " << s << " node " << k;
      (got ? kept : pruned)++;
    }
  EXPECT_GT(kept, 0);
  std::printf("%d blocks kept, %d pruned (the fixed bottom)\n", kept, pruned);
}

TEST(Slots, ReleaseMovesTheLastSlotAndBuffersAreRecycled) {
  // Churn through every touchable node (more of them than the pool of index buffers), releasing random slots, and
  // check all of C_SS and of_node after every change.
  const ContactModel& m = *block().contact;
  const std::vector<std::uint32_t> nodes = touchable(m, 33);
  auto slots = std::make_unique<Slots>(m);
  std::mt19937_64 rng(34);
  double reads = 0;
  std::size_t next = 0;
  int releases = 0, moves = 0;
  for (int round = 0; round < 3 * static_cast<int>(nodes.size()); ++round) {
    const bool add = slots->num < 12 || (slots->num < 30 && rng() % 2 == 0);
    if (add) {
      const std::uint32_t v = nodes[next++ % nodes.size()];
      if (slots->of_node(v) >= 0) continue;
      const int before = slots->num;
      const double r0 = reads;
      ASSERT_EQ(slots->acquire(v, &reads), before);
      ASSERT_EQ(reads - r0, before);
    } else {
      const int s = static_cast<int>(rng() % static_cast<std::uint64_t>(slots->num));
      const int last = slots->num - 1;
      const std::uint32_t gone = slots->node[static_cast<std::size_t>(s)];
      const std::uint32_t last_node = slots->node[static_cast<std::size_t>(last)];
      const std::uint32_t last_gen = slots->gen[static_cast<std::size_t>(last)];
      ASSERT_EQ(slots->release(s), last);
      ++releases;
      EXPECT_EQ(slots->of_node(gone), -1);
      EXPECT_EQ(slots->num, last);
      if (s != last) {
        ++moves;
        EXPECT_EQ(slots->node[static_cast<std::size_t>(s)], last_node);
        EXPECT_EQ(slots->gen[static_cast<std::size_t>(s)], last_gen);
        EXPECT_EQ(slots->of_node(last_node), s);
      }
    }
    check_slots(m, *slots, add ? "after an acquire" : "after a release");
    if (HasFatalFailure()) return;
  }
  EXPECT_GT(next, nodes.size() + 30) << "the churn must have recycled index buffers";
  EXPECT_GT(moves, 20);
  // The recycled index buffers read the right blocks for every stored node.
  for (int a = 0; a < slots->num; ++a)
    for (std::uint32_t k = 0; k < m.num_stored(); ++k) {
      double out[9];
      M3 ref;
      const bool has = m.block(k, slots->cand[static_cast<std::size_t>(a)], &ref);
      ASSERT_EQ(slots->block(a, k, out), has) << "slot " << a << " node " << k;
      const M3 got = Eigen::Map<const RowMajor3>(out);
      ASSERT_TRUE(got == ref) << "slot " << a << " node " << k;
    }
  // clear() forgets every slot.
  slots->clear();
  EXPECT_EQ(slots->num, 0);
  for (std::uint32_t k = 0; k < m.num_stored(); ++k) ASSERT_EQ(slots->of_node(k), -1) << "node " << k;
  for (int i = 0; i < 5; ++i) ASSERT_EQ(slots->acquire(nodes[static_cast<std::size_t>(i)], &reads), i);
  check_slots(m, *slots, "after clear and acquires");
  std::printf("%d releases (%d moved a slot), %zu acquires\n", releases, moves, next);
}

TEST(Slots, AcquireFailsWhenFull) {
  const ContactModel& m = *block().contact;
  const std::vector<std::uint32_t> nodes = touchable(m, 35);
  auto slots = std::make_unique<Slots>(m);
  double reads = 0;
  for (int i = 0; i < kMaxSlots; ++i) ASSERT_EQ(slots->acquire(nodes[static_cast<std::size_t>(i)], &reads), i);
  EXPECT_EQ(slots->acquire(nodes[kMaxSlots], &reads), -1);
  EXPECT_EQ(slots->num, kMaxSlots);
  EXPECT_EQ(slots->of_node(nodes[kMaxSlots]), -1);
  EXPECT_EQ(slots->acquire(nodes[3], &reads), 3) << "one it holds is still found";
  // Spot-check the far corner of C_SS (the last rows and columns of the kLd x kLd buffer).
  for (int a : {0, kMaxSlots - 2, kMaxSlots - 1})
    for (int b : {0, kMaxSlots - 1}) ASSERT_TRUE(css_block(*slots, a, b) == expected_block(m, *slots, a, b));
}

// The direct sum over the slots of C(node, candidate of slot) f_slot.
Eigen::Vector3d direct_u(const ContactModel& m, const Slots& s, std::uint32_t node, const std::vector<double>& f) {
  Eigen::Vector3d u = Eigen::Vector3d::Zero();
  for (int b = 0; b < s.num; ++b) {
    const auto bi = static_cast<std::size_t>(b);
    u += bank_block(m, node, s.cand[bi]) * Eigen::Vector3d(f[3 * bi], f[3 * bi + 1], f[3 * bi + 2]);
  }
  return u;
}

std::vector<double> random_forces(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<double> f(3 * static_cast<std::size_t>(kMaxSlots), 0.0);
  for (double& x : f) x = u(rng);
  return f;
}

// Near entry e's displacement against the direct sum, and how many blocks it read.
double check_near(const ContactModel& m, Near& near, int e, const Slots& s, const std::vector<double>& f,
                  const char* what) {
  double reads = 0;
  const Eigen::Vector3d u = near.displacement(e, s, f.data(), &reads);
  const Eigen::Vector3d ref = direct_u(m, s, near.node[static_cast<std::size_t>(e)], f);
  EXPECT_LT((u - ref).norm(), 1e-12 * (ref.norm() + 1e-300) + 1e-300)
      << what << ": entry " << e << " (node " << near.node[static_cast<std::size_t>(e)] << ") " << u.transpose()
      << " vs " << ref.transpose();
  return reads;
}

TEST(Near, DisplacementIsTheDirectSumAndFollowsTheSlots) {
  const ContactModel& m = *block().contact;
  const std::vector<std::uint32_t> nodes = touchable(m, 36);
  auto slots = std::make_unique<Slots>(m);
  auto near = std::make_unique<Near>(m);
  std::mt19937_64 rng(37);
  double reads = 0;
  for (int i = 0; i < 20; ++i) slots->acquire(nodes[static_cast<std::size_t>(i)], &reads);
  // Near nodes: some that are slots too, most not.
  std::vector<std::uint32_t> watched(nodes.begin() + 15, nodes.begin() + 45);
  for (std::uint32_t v : watched) {
    const int e = near->add(v);
    ASSERT_EQ(e, near->num - 1);
  }
  std::vector<double> f = random_forces(rng);
  for (int e = 0; e < near->num; ++e) {
    EXPECT_EQ(check_near(m, *near, e, *slots, f, "first"), slots->num) << "a block per slot, once";
    EXPECT_EQ(check_near(m, *near, e, *slots, f, "again"), 0) << "the blocks are kept";
  }
  // New forces: nothing to read.
  f = random_forces(rng);
  for (int e = 0; e < near->num; ++e) EXPECT_EQ(check_near(m, *near, e, *slots, f, "new forces"), 0);
  // A new slot: one block each.
  slots->acquire(nodes[100], &reads);
  for (int e = 0; e < near->num; ++e) EXPECT_EQ(check_near(m, *near, e, *slots, f, "new slot"), 1);
  // Release slots in the middle: the last moves into the hole, its column of blocks with it (nothing to read); the
  // forces move as the solver moves them.
  for (int s : {4, 0, 11}) {
    const int from = slots->release(s);
    ASSERT_NE(from, s);
    near->slot_moved(from, s, *slots);
    for (int j = 0; j < 3; ++j) f[static_cast<std::size_t>(3 * s + j)] = f[static_cast<std::size_t>(3 * from + j)];
    for (int e = 0; e < near->num; ++e) EXPECT_EQ(check_near(m, *near, e, *slots, f, "slot moved"), 0);
  }
  // Release the last slot (nothing moves), then a new node takes that index: its blocks must be read afresh.
  const int last = slots->num - 1;
  ASSERT_EQ(slots->release(last), last);
  for (int e = 0; e < near->num; ++e) EXPECT_EQ(check_near(m, *near, e, *slots, f, "last released"), 0);
  ASSERT_EQ(slots->acquire(nodes[101], &reads), last);
  for (int e = 0; e < near->num; ++e) EXPECT_EQ(check_near(m, *near, e, *slots, f, "index reused"), 1);
  // A slot moved onto an index whose blocks an entry never read: they are read then, not taken from the move.
  near->add(nodes[102]);
  const int fresh = near->num - 1;
  const int from = slots->release(2);
  near->slot_moved(from, 2, *slots);
  for (int j = 0; j < 3; ++j) f[static_cast<std::size_t>(6 + j)] = f[static_cast<std::size_t>(3 * from + j)];
  EXPECT_EQ(check_near(m, *near, fresh, *slots, f, "fresh entry"), slots->num);
  for (int e = 0; e < fresh; ++e) EXPECT_EQ(check_near(m, *near, e, *slots, f, "after move"), 0);
}

TEST(Near, AddRemoveKeepOfNodeConsistent) {
  const ContactModel& m = *block().contact;
  const std::vector<std::uint32_t> nodes = touchable(m, 38);
  auto slots = std::make_unique<Slots>(m);
  auto near = std::make_unique<Near>(m);
  std::mt19937_64 rng(39);
  double reads = 0;
  for (int i = 0; i < 10; ++i) slots->acquire(nodes[static_cast<std::size_t>(i)], &reads);
  const std::vector<double> f = random_forces(rng);
  auto consistent = [&](const char* what) {
    int listed = 0;
    for (std::uint32_t k = 0; k < m.num_stored(); ++k)
      if (const int e = near->of_node(k); e >= 0) {
        ++listed;
        ASSERT_LT(e, near->num) << what;
        ASSERT_EQ(near->node[static_cast<std::size_t>(e)], k) << what;
      }
    ASSERT_EQ(listed, near->num) << what;
  };
  std::size_t next = 0;
  for (int round = 0; round < 300; ++round) {
    if (near->num < 5 || (near->num < 60 && rng() % 3 != 0)) {
      const std::uint32_t v = nodes[next++ % nodes.size()];
      const int had = near->of_node(v);
      const int e = near->add(v);
      if (had >= 0) {
        EXPECT_EQ(e, had) << "adding a watched node returns its entry";
      } else {
        EXPECT_EQ(e, near->num - 1);
        EXPECT_TRUE(std::isinf(near->slack[static_cast<std::size_t>(e)]) &&
                    near->slack[static_cast<std::size_t>(e)] < 0);
        EXPECT_EQ(near->sqrt_norm[static_cast<std::size_t>(e)],
                  std::sqrt(m.bank().candidates()[static_cast<std::size_t>(m.candidate(v))].c_nn_norm));
        EXPECT_EQ(check_near(m, *near, e, *slots, f, "added"), slots->num);
      }
    } else {
      const int e = static_cast<int>(rng() % static_cast<std::uint64_t>(near->num));
      const int last = near->num - 1;
      const std::uint32_t gone = near->node[static_cast<std::size_t>(e)];
      const std::uint32_t moved = near->node[static_cast<std::size_t>(last)];
      near->u[static_cast<std::size_t>(last)] = Eigen::Vector3d(1, 2, 3);  // per-entry state travels with it
      near->remove(e, 3 * slots->num);
      EXPECT_EQ(near->of_node(gone), -1);
      EXPECT_EQ(near->num, last);
      if (e != last) {
        EXPECT_EQ(near->node[static_cast<std::size_t>(e)], moved);
        EXPECT_EQ(near->of_node(moved), e);
        EXPECT_EQ(near->u[static_cast<std::size_t>(e)], Eigen::Vector3d(1, 2, 3));
        EXPECT_EQ(check_near(m, *near, e, *slots, f, "moved entry"), 0) << "its blocks moved with it";
      }
    }
    consistent("churn");
    if (HasFatalFailure()) return;
  }
  near->clear();
  EXPECT_EQ(near->num, 0);
  consistent("clear");
  EXPECT_EQ(near->add(nodes[0]), 0);
  EXPECT_EQ(check_near(m, *near, 0, *slots, f, "after clear"), slots->num);
}

}  // namespace
}  // namespace tensorhap::rt::detail
