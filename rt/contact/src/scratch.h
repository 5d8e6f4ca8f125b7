// What the contact solver keeps between ticks besides its outputs (ContactState::scratch). Private to rt/contact.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <vector>

#include "blocks.h"
#include "broad_phase.h"
#include "geometry.h"
#include "inverse.h"
#include "tensorhap/rt/contact.h"

namespace tensorhap::rt::detail {

/// The solver's side of a ContactPoint (same index).
struct PointWork {
  bool held = false;  ///< three rows (the axes): held where it is; else one normal row
  int nrows = 0;
  int row[3] = {-1, -1, -1};
  double lam[3] = {0, 0, 0};              ///< its rows' multipliers (held: the force; normal row: the normal force)
  double info = 1;                        ///< new-information ratio when its rows joined the inverse
  V3 a_m = V3::Zero(), b_m = V3::Zero();  ///< normal row: the directions the inverse has for it
  double eps_m = 0;                       ///< the own compliance the inverse has for it
  double w_m[3] = {0, 0, 0};              ///< the weights the inverse has for it
  double entry0 = 0;                      ///< entry depth when it joined (the relaxation's schedule)
  V3 x_lin = V3::Zero();                  ///< one row: where it was linearized (its deformed position then)
  double exit_hand = 0;                   ///< one row: the tool's (hand pose) depth along n at x_lin
  double slid = 0;                        ///< held: how far it has slid this tick (m)
  int fade = 0;                           ///< > 0: letting go, this many ticks into it (no rows then)
  V3 fade_f0 = V3::Zero();                ///< the force it let go from
  V3 u = V3::Zero();                      ///< displacement (last solve)
  V3 rel_last = V3::Zero(), rel_prev = V3::Zero();  ///< x - tool tip at the end of the last two ticks
  int have_rel = 0;                                 ///< how many of those are set (0..2)
  int tri = -1;                                     ///< footprint sample: its triangle
  int sample = -1;                                  ///< footprint sample: which of the tool's pattern
};

struct Scratch {
  explicit Scratch(const ContactModel& model);
  /// Becomes a copy of `o` (same model). Not for the RT thread (tests, replays).
  void assign(const Scratch& o);

  Slots slots;
  Near near;
  Inverse inv;
  BroadPhase broad;
  std::array<PointWork, kMaxPoints> pw{};

  // The rows of the system, in the inverse's order: owner point, component, constraint direction a, force
  // direction b, right-hand side, own compliance (regularization), multiplier.
  std::array<int, kMaxRows> row_point{}, row_k{};
  std::array<V3, kMaxRows> a{}, b{};
  std::array<double, kMaxRows> rhs{}, eps{}, lam{}, res{}, delta{}, out{};

  // Slot forces and displacements of the last operator application (3 per slot), and the forces of the last
  // near-node evaluation round.
  std::array<double, 3 * kMaxSlots> fs{}, us{}, fs_eval{};
  // Tools: force on the organ (sum of its points' forces), the cores (handle pose and proxy), travel so far.
  std::array<V3, kMaxTools> f_tool{};
  std::array<V3, kMaxTools> proxy_tip{};
  std::array<double, kMaxTools> travel{};
  std::array<V3, kMaxTools> last_proxy{};
  std::array<bool, kMaxTools> have_last{};
  std::array<std::uint32_t, kMaxTools> active_ticks{};  ///< consecutive ticks each tool has been active
  std::array<V3, kMaxTools> frame_ax{}, frame_e1{};     ///< per tool: footprint pattern axis (into the organ), in-plane
  std::array<bool, kMaxTools> have_frame{};
  std::array<V3, kMaxTools> frame_at{};               ///< per tool: its core when the frame last searched the surface
  std::array<std::uint32_t, kMaxTools> frame_list{};  ///< ... and the listing stamp then
  std::array<std::array<std::uint32_t, 1>, kMaxTools> sample_left{};  ///< per tool and sample: tick it last left
  double phi = 0;  ///< cumulative sum over evaluation rounds of sum_s sqrt(||C_ss||) |change of slot force|

  std::uint32_t tick = 0;
  std::uint32_t list_stamp = 0;
  std::vector<std::uint32_t> left_tick;  ///< per stored node: the tick it last left the contact
  std::vector<std::int32_t> node_point;  ///< per stored node: its node point, or -1
  double last_contraction = 0;           ///< refinement: residual ratio of the last step
  bool refresh_due = false;
};

/// The solver's bookkeeping is consistent (slot references, rows, node points): for tests. Returns "" or what is
/// wrong (a static string).
const char* check_invariants(const ContactState& s, const ContactModel& m) noexcept;

}  // namespace tensorhap::rt::detail
