// Contact between rigid tools and the organ, solved from the bank's compliance blocks every tick.
//
// A tool is a finite-size rigid body (a sphere, or a capsule = shaft + round tip) that does not rotate (3-DoF
// devices). Its contact with the organ is a set of constraint *points* on the surface: touchable surface nodes
// found inside the tool, and, where the surface is coarse next to the tool, *footprint samples*: a fixed pattern of
// rays across the tool (its centre and two rings), each pressing the surface point it meets (interpolated from the
// triangle's three nodes) to the tool's surface along the tool's axis (so a tool smaller than the triangles meets
// them, and a deep press sits in its dent instead of slipping off a single node). With C the bank's compliance
// (u = C f), the point forces f solve the small dense system the active set defines. Laws (per point):
//   sticky        the point holds where it touched while |f_t| <= sticky_mu f_n (Cotin et al.'s no-slip law, with a
//                 wide cone so that a point lifting off lets go of its tangential force with its normal force)
//   frictionless  only the normal component is imposed: the point lies on the tool surface
//   coulomb       held while |f_t| <= mu f_n, otherwise it slips with |f_t| = mu f_n
// No point pulls on a tool (no adhesion); a node found inside a tool joins the contact at zero force and is brought
// out to the tool's surface over `entry_ticks` ticks (a thin compliant layer: the force is continuous when points
// come and go); a device tool can be coupled to its handle through a spring (`ToolSpec::coupling_N_per_m`, Colgate's
// virtual coupling), so the device never renders more than that stiffness, however stiff the organ.
//
// The solve is exact for the current set: the tick's system is solved by iterative refinement against the exact
// operator with an explicit inverse kept from tick to tick (rank updates when points come and go, a refresh when
// the rows have drifted), so a tick costs O(points^2), not O(points^3), and the active set starts from last tick's.
// Every tick's work is counted and bounded by `budget_us`: when the next step would exceed it, the tick ends with
// the forces of the last exact solve of the current set and kOverBudget (the rest is finished in the next ticks).
//
// ContactSolver is built before start (validates, throws std::invalid_argument); step() is the real-time method:
// noexcept, no allocation, no locks, no system calls. What step() reports is in ContactState's outputs; everything
// else it keeps between ticks is in ContactState::scratch (opaque).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <memory>
#include <span>

#include "tensorhap/rt/contact_model.h"

namespace tensorhap::rt {

inline constexpr int kMaxTools = 4;
inline constexpr int kMaxPoints = 128;                        ///< hard ceiling of ContactConfig::max_points
inline constexpr int kMaxSlots = kMaxPoints + 2 * kMaxTools;  ///< distinct nodes the points may involve
inline constexpr int kMaxRows = 3 * kMaxPoints;
inline constexpr int kMaxNearTriangles = 2048;  ///< per tool per broad-phase query
inline constexpr int kMaxNearNodes = 512;       ///< touchable nodes watched near the tools, all tools

enum class ContactLaw : std::uint8_t { kSticky, kFrictionless, kCoulomb };
enum class ToolShape : std::uint8_t { kSphere, kCapsule };

struct ToolSpec {
  ToolShape shape = ToolShape::kSphere;
  double radius_m = 0.005;
  double length_m = 0;                              ///< capsule: shaft length between the two sphere centres
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  ///< capsule: unit direction from the tip up the shaft
  /// Virtual coupling between the pose given to step() (the handle) and the tool in the scene (the proxy): a spring
  /// of this stiffness, N/m. The tool then sits where the spring and the organ balance, and the force is that of
  /// the organ at the proxy; the stiffness the handle feels is at most this. 0: no coupling (the tool is at its pose;
  /// a fixed tool, or a unit test of the organ alone).
  double coupling_N_per_m = 0;
};

/// Where a tool is this tick: its tip (sphere centre, or the capsule's lower sphere centre), scene frame, m. With a
/// coupling, this is the handle's pose; ToolResult::proxy_tip_m says where the tool is.
struct ToolPose {
  Eigen::Vector3d tip_m = Eigen::Vector3d::Zero();
  bool active = false;  ///< false: the tool is away (it touches nothing)
};

struct ContactConfig {
  ContactLaw law = ContactLaw::kFrictionless;
  double mu = 0.3;                ///< coulomb: friction coefficient
  double sticky_mu = 3.0;         ///< sticky: the cone a held point may not leave (a point that lifts off slips off)
  int max_points = 0;             ///< cap on the points of all tools (kCapReached when it binds); 0: points_cap_for
  int max_iterations = 16;        ///< active-set passes per tick (each: solve, check); kNotConverged when exhausted
  double regularization = 1e-10;  ///< added to every row's diagonal, relative to the row's own compliance
  double face_compliance = 1e-3;  ///< a footprint sample's extra compliance, relative to its own: bounded
                                  ///< conditioning where it meets a node (its force is this much softer)
  bool footprint_samples = true;  ///< samples where the surface is coarse for the tool (off: nodes only, an ablation)
  int entry_ticks = 16;           ///< ticks over which a point found inside a tool is brought to its surface
                                  ///< (0: at once, the force jumps by what it missed)
  double budget_us = 250;         ///< contact work per tick, in µs of the reference machine (kWorkPerUs)
  /// Validates; throws std::invalid_argument naming the field ("contact.max_points must be in 0..128, got -1").
  void validate() const;
};

/// Work units (multiply-adds of the solver's dense kernels) per µs that ContactConfig::budget_us assumes: measured
/// on the reference machine (docs/benchmarks.md, "Per-tick compute"); tensorhap-bench-tick reports this machine's.
inline constexpr double kWorkPerUs = 2000.0;

/// Status bits of the last step (not faults by themselves: the controller decides).
enum ContactStatus : std::uint32_t {
  kContactOk = 0,
  kCapReached = 1u << 0,      ///< a point could not be added: max_points binds
  kNotConverged = 1u << 1,    ///< violations remained after max_iterations passes (they are resolved next tick)
  kIllConditioned = 1u << 2,  ///< a point nearly repeated others (its new information < 1e-8 of its diagonal)
  kSolveFailed = 1u << 3,     ///< the solve broke down (non-finite): forces set to zero
  kNearTruncated = 1u << 4,   ///< more triangles/nodes near a tool than the fixed buffers hold
  /// A point, or a node near a tool, moved more than kLinearDispLimit local element sizes (ContactModel::local_edge_m):
  /// outside the linear regime the bank models. Forces stay finite and linear in the displacement, but are not
  /// physical.
  kOutsideLinear = 1u << 5,
  kOverBudget = 1u << 6,  ///< the tick's work reached budget_us: the forces are those of the last completed solve
  /// A held point slid as far as it may in one tick (a slip speed of 5 % of the tool radius per tick): its force is
  /// brought back into its cone over the next ticks (a stretched point letting go without snapping back).
  kSlipLimited = 1u << 7,
};

/// Displacement, in local element sizes, beyond which a contact point is outside the linear regime: at about one
/// element size the elements around it can turn inside out, which linear elasticity does not see. The same limit
/// as the offline query's warning (tensorhap/builder/evaluate.h, builder::kLinearDispLimit).
inline constexpr double kLinearDispLimit = 1.0;

/// One active constraint point.
struct ContactPoint {
  std::int8_t tool = -1;
  bool face = false;  ///< a footprint sample, interpolated on a surface triangle (else a node point, weight 1)
  bool slip = false;  ///< normal row only: frictionless, or a sticky/coulomb point slipping
  std::uint8_t num_nodes = 0;
  std::uint32_t node[3] = {0, 0, 0};                 ///< stored-node indices
  double w[3] = {0, 0, 0};                           ///< interpolation weights
  std::int16_t slot[3] = {-1, -1, -1};               ///< the solver's slot of each node (the same slot = the same node)
  Eigen::Vector3d anchor = Eigen::Vector3d::Zero();  ///< held point: where it is held, relative to the tool tip
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();  ///< unit, from the tool into the organ
  Eigen::Vector3d force_N = Eigen::Vector3d::Zero();   ///< force the tool applies to the organ at this point
  Eigen::Vector3d disp_m = Eigen::Vector3d::Zero();    ///< displacement of the point
  Eigen::Vector3d slip_dir = Eigen::Vector3d::Zero();  ///< slipping: unit direction of the tangential force
  double depth_m = 0;  ///< how deep the point's deformed position is inside the tool (> 0: inside)
  double entry_m = 0;  ///< what is left of its entry depth: it is held this much inside the tool, shrinking to 0
};

struct ToolResult {
  Eigen::Vector3d force_N = Eigen::Vector3d::Zero();  ///< force the organ applies to the tool (scene frame)
  int num_points = 0;
  double indentation_m = 0;  ///< largest displacement of the tool's points
  /// Where the tool is: the pose given to step() less what the coupling spring took up (force / stiffness).
  Eigen::Vector3d proxy_tip_m = Eigen::Vector3d::Zero();
};

namespace detail {
struct Scratch;  // rt/contact/src/scratch.h
}

/// Everything step() changes. Construct it (allocates) before start, for one ContactModel.
struct ContactState {
  explicit ContactState(const ContactModel& model);
  ~ContactState();
  /// Deep copies (for the same model): what is in use is copied, so they cost what the contact holds. Not for the RT
  /// thread (allocating, O(near nodes x slots)); for replays and tests.
  ContactState(const ContactState& o);
  ContactState& operator=(const ContactState& o);

  // --- outputs of the last step
  std::uint32_t status = kContactOk;
  int iterations = 0;  ///< active-set passes of the last step
  std::array<ToolResult, kMaxTools> tools{};
  std::array<ContactPoint, kMaxPoints> points{};
  int num_points = 0;
  /// Smallest "new information" ratio of the current points (the Schur complement of a point's rows against the
  /// points before it, over its diagonal, when it joined: a Cholesky pivot^2 / diagonal); 1 with no points.
  double min_pivot_ratio = 1;
  double work = 0;  ///< work units the last step used (see kWorkPerUs)
  /// Touchable nodes inside a tool that the contact leaves free, on purpose: material the tool has gone round (the
  /// far side of a lobe a press squashed through, or nodes already deep inside when first seen), and nodes that
  /// would pull if held (the rest of the contact holds them in). Only beyond the linear regime (docs/contact.md).
  int unheld_inside = 0;
  int num_near = 0;   ///< touchable nodes near the tools (the near-node table)
  int num_slots = 0;  ///< distinct nodes carrying force
  /// Cumulative counts (never reset by step): inverse refreshes, rank updates (points joining, leaving or changing
  /// rows), refinement steps, and near-node evaluations against evaluations skipped by their bound.
  std::uint64_t refreshes = 0, rank_updates = 0, refine_steps = 0, evaluations = 0, evaluations_skipped = 0;

  // --- working storage, opaque to callers
  std::unique_ptr<detail::Scratch> scratch;

 private:
  const ContactModel& model_;
};

class ContactSolver {
 public:
  /// Validates the config and the tools; throws std::invalid_argument. Keeps references to `model`.
  ContactSolver(const ContactModel& model, const ContactConfig& config, std::span<const ToolSpec> tools);

  const ContactModel& model() const noexcept { return model_; }
  const ContactConfig& config() const noexcept { return config_; }
  int num_tools() const noexcept { return num_tools_; }
  const ToolSpec& tool(int i) const noexcept { return tools_[static_cast<std::size_t>(i)]; }

  /// THE real-time method: contact detection and forces for this tick's tool poses (one per tool).
  /// noexcept, allocation-free, lock-free, no system calls.
  void step(std::span<const ToolPose> poses, ContactState* s) const noexcept;

  /// Displacement of stored node k under the last step's forces (u_k = sum C_kn f_n). RT-safe, O(points log).
  Eigen::Vector3d displacement(const ContactState& s, std::uint32_t k) const noexcept;

  /// The tangent stiffness of tool t's contact at the last step: dF/dx (N/m, scene frame), the change of the force
  /// on the tool per metre of its pose (handle) with the active set held, coupling included. RT-safe, O(rows^2).
  Eigen::Matrix3d tangent_stiffness(const ContactState& s, int t) const noexcept;

  /// Clears every point (tools released). RT-safe.
  static void reset(ContactState* s) noexcept;

 private:
  const ContactModel& model_;
  ContactConfig config_;
  std::array<ToolSpec, kMaxTools> tools_{};
  std::array<bool, kMaxTools> samples_on_{};
  int num_tools_ = 0;
};

/// The median longest edge of the touchable surface's triangles (m): against it, footprint samples are used for a
/// tool of radius r when it exceeds r / 2. Not RT-safe.
double median_touchable_edge(const ContactModel& model);

/// The points cap a scene needs: for every tool, the touchable nodes its whole surface can cover (its area over
/// the area per node of the finest touchable surface nearby, i.e. a press deep enough to wrap the tool), with a
/// margin, at most kMaxPoints. Not RT-safe (scans the surface).
int points_cap_for(const ContactModel& model, std::span<const ToolSpec> tools);

}  // namespace tensorhap::rt
