// Contact between rigid tools and the organ, solved exactly from the bank's compliance blocks every tick.
//
// A tool is a finite-size rigid body (a sphere, or a capsule = shaft + round tip) that does not rotate (3-DoF
// devices). Its contact with the organ is a set of constraint *points* on the surface: every touchable surface node
// whose deformed position is inside the tool, and the tool's *tip point*, the closest point of the deformed surface
// to the tool's core, interpolated over the touched triangle (so a tool smaller than the triangles still meets the
// surface, and the force does not jump as the tool slides from one triangle to the next). With C the bank's
// compliance (u = C f), the forces f on the points are the solution of the small dense system the active set
// defines; the active set is iterated so that no point pulls on the tool (no adhesion) and no free touchable node
// ends up inside a tool. Models:
//   sticky        a point follows the tool point it first touched (3 constraints per point), as in Cotin et al.
//   frictionless  only the normal component is imposed: the point lies on the tool surface (1 constraint)
//   coulomb       sticky while |f_t| <= mu f_n, otherwise it slips with |f_t| = mu f_n and is re-anchored
// All tools are solved together (they interact through the organ), so a second tool sees the surface the first
// one deformed; only nodes near a tool are evaluated.
//
// ContactSolver is built before start (validates, throws std::invalid_argument); step() is the real-time method:
// noexcept, no allocation, no locks, no system calls; all that changes lives in ContactState.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "tensorhap/rt/contact_model.h"

namespace tensorhap::rt {

inline constexpr int kMaxTools = 4;
inline constexpr int kMaxPoints = 64;                         ///< hard ceiling of ContactConfig::max_points
inline constexpr int kMaxSlots = kMaxPoints + 3 * kMaxTools;  ///< distinct nodes the points may involve
inline constexpr int kMaxRows = 3 * kMaxPoints;
inline constexpr int kMaxNearTriangles = 1024;  ///< per tool per tick
inline constexpr int kMaxNearNodes = 1024;      ///< all tools, per tick

enum class ContactLaw : std::uint8_t { kSticky, kFrictionless, kCoulomb };
enum class ToolShape : std::uint8_t { kSphere, kCapsule };

struct ToolSpec {
  ToolShape shape = ToolShape::kSphere;
  double radius_m = 0.005;
  double length_m = 0;                              ///< capsule: shaft length between the two sphere centres
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  ///< capsule: unit direction from the tip up the shaft
};

/// Where a tool is this tick: its tip (sphere centre, or the capsule's lower sphere centre), scene frame, m.
struct ToolPose {
  Eigen::Vector3d tip_m = Eigen::Vector3d::Zero();
  bool active = false;  ///< false: the tool is away (it touches nothing)
};

struct ContactConfig {
  ContactLaw law = ContactLaw::kFrictionless;
  double mu = 0.3;                ///< Coulomb friction coefficient
  int max_points = 32;            ///< cap on the active set (all tools); status kCapReached when it binds
  int max_iterations = 40;        ///< active-set solves (one flip each) per tick; status kNotConverged when exhausted
  double regularization = 1e-10;  ///< added to the diagonal, relative to the mean diagonal of the system
  bool tip_points = true;         ///< interpolated tip points (off: nodes only, as a point-contact ablation)
  /// Validates; throws std::invalid_argument naming the field ("contact.max_points must be in 1..64, got 0").
  void validate() const;
};

/// Status bits of the last step (not faults by themselves: the controller decides).
enum ContactStatus : std::uint32_t {
  kContactOk = 0,
  kCapReached = 1u << 0,      ///< a point could not be added: max_points binds
  kNotConverged = 1u << 1,    ///< the active set still changed after max_iterations solves
  kIllConditioned = 1u << 2,  ///< a pivot was tiny relative to the diagonal (regularization dominated)
  kSolveFailed = 1u << 3,     ///< the dense solve broke down: forces set to zero
  kNearTruncated = 1u << 4,   ///< more triangles/nodes near a tool than the fixed buffers hold
  /// A point moved more than kLinearDispLimit local element sizes (ContactModel::local_edge_m of its nodes): outside
  /// the linear regime the bank models. Forces stay finite and linear in the displacement, but are not physical.
  kOutsideLinear = 1u << 5,
};

/// Displacement, in local element sizes, beyond which a contact point is outside the linear regime: at about one
/// element size the elements around it can turn inside out, which linear elasticity does not see. The same limit
/// as the offline query's warning (tensorhap/builder/evaluate.h, builder::kLinearDispLimit).
inline constexpr double kLinearDispLimit = 1.0;

/// One active constraint point.
struct ContactPoint {
  std::int8_t tool = -1;
  bool tip = false;   ///< an interpolated tip point (else a node point with one weight of 1)
  bool slip = false;  ///< coulomb: slipping
  bool slid = false;  ///< coulomb: slipped in the last step (re-anchored where it went)
  std::uint8_t num_nodes = 0;
  std::uint32_t node[3] = {0, 0, 0};  ///< stored-node indices
  double w[3] = {0, 0, 0};            ///< interpolation weights
  std::int16_t slot[3] = {-1, -1, -1};
  Eigen::Vector3d anchor = Eigen::Vector3d::Zero();    ///< sticky/coulomb: the touched tool point, relative to the tip
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();    ///< unit, from the tool into the organ
  Eigen::Vector3d force_N = Eigen::Vector3d::Zero();   ///< force the tool applies to the organ at this point
  Eigen::Vector3d disp_m = Eigen::Vector3d::Zero();    ///< displacement of the point
  Eigen::Vector3d slip_dir = Eigen::Vector3d::Zero();  ///< coulomb, while slipping: unit tangential force direction
  double depth_m = 0;                                  ///< how deep the point's deformed position is inside the tool
};

struct ToolResult {
  Eigen::Vector3d force_N = Eigen::Vector3d::Zero();  ///< force the organ applies to the tool (scene frame)
  int num_points = 0;
  double indentation_m = 0;  ///< largest displacement of the tool's points
};

/// Everything step() changes. Construct it (allocates) before start, for one ContactModel.
struct ContactState {
  explicit ContactState(const ContactModel& model);

  // --- outputs of the last step
  std::uint32_t status = kContactOk;
  int iterations = 0;
  std::array<ToolResult, kMaxTools> tools{};
  std::array<ContactPoint, kMaxPoints> points{};
  int num_points = 0;
  /// Smallest pivot^2 / its diagonal over the rows of every factor the last step solved with, reused rows included
  /// (a factor kept from an earlier tick still carries its ratio); 1 when nothing was solved.
  double min_pivot_ratio = 1;
  /// Cumulative counts (never reset by step): rows factored afresh, and rows whose factor was reused when the active
  /// set grew or lost a later point within a tick (Cholesky resumed at the first changed row).
  std::uint64_t factored_rows = 0, reused_rows = 0;

  // --- working storage (opaque to callers)
  struct Slot {
    std::uint32_t node = 0;       // stored node
    std::uint32_t candidate = 0;  // its candidate index
    int refs = 0;
  };
  std::array<Slot, kMaxSlots> slots{};
  // Per slot, the index of block C(k, slot's candidate) for every stored node k (-1: pruned): an O(1) lookup in
  // place of a binary search, filled when a slot takes a new candidate (kept while the slot is free, so the same
  // node coming back costs nothing).
  std::vector<std::int32_t> slot_index;                // kMaxSlots * num_stored
  std::array<std::int64_t, kMaxSlots> slot_indexed{};  // the candidate slot_index holds, or -1
  std::vector<double> cache;                           // kMaxSlots^2 blocks C(slot a, slot b), 9 each, row-major
  std::vector<double> w_mat, rhs, lambda;              // the dense system, kMaxRows^2 and kMaxRows
  std::vector<int> piv;
  std::array<int, kMaxRows> row_point{};
  std::array<double, kMaxRows> row_ratio{};  // per row of the Cholesky factor in w_mat: its pivot^2 / its diagonal
  std::array<Eigen::Vector3d, kMaxRows> row_a{}, row_b{};
  std::array<int, kMaxTools> num_near_tri{};
  std::array<std::uint32_t, kMaxTools * kMaxNearTriangles> tool_tri{};
  // Per tool, the touchable nodes of its query's triangles, each once (rebuilt with the query, not every tick).
  std::array<int, kMaxTools> num_tool_nodes{};
  std::array<std::uint32_t, kMaxTools * kMaxNearNodes> tool_node{};
  std::vector<std::uint32_t> node_qmark;  // per stored node: the query stamp that listed it
  std::uint32_t qstamp = 0;
  // This tick's near nodes: every point's nodes and the tool nodes that could be inside their tool; their
  // displacements are evaluated. tool_eval lists, per tool, the indices into near_node of its candidates.
  std::array<std::uint32_t, kMaxNearNodes> near_node{};
  std::array<Eigen::Vector3d, kMaxNearNodes> near_disp{};
  int num_near_nodes = 0;
  std::array<int, kMaxTools> num_tool_eval{};
  std::array<std::int32_t, kMaxTools * kMaxNearNodes> tool_eval{};
  // The tip search's last result per tool (it depends on the pose only): reused while the tool does not move.
  std::array<Eigen::Vector3d, kMaxTools> tip_a{}, tip_b{};
  std::array<std::int32_t, kMaxTools> tip_tri{};  // -1: no triangle; valid when tip_memo
  std::array<std::array<double, 3>, kMaxTools> tip_w{};
  std::array<bool, kMaxTools> tip_memo{};
  std::array<Eigen::Vector3d, kMaxTools> last_tip;  // NaN: none yet
  // The broad phase's last query per tool (core segment and radius, -1: none): its triangles are reused while the
  // tool stays inside it, so a slow or fixed tool does not query the BVH every tick.
  std::array<Eigen::Vector3d, kMaxTools> query_a{}, query_b{};
  std::array<double, kMaxTools> query_radius{};
  std::vector<std::uint32_t> node_mark;  // per stored node: stamp of the tick it was gathered in
  std::vector<std::int32_t> node_near;   // per stored node: index into near_node (valid when marked)
  std::vector<std::int32_t> node_point;  // per stored node: the node point it belongs to, or -1
  std::uint32_t stamp = 0;
  std::vector<std::uint32_t> node_hint_stamp;  // per stored node: the tick stamp of its last evaluation
  std::uint32_t hint_floor = 0;  // evaluations at or before this stamp predate a release: not used by the filter
  // The last tick's final evaluation: u of every near node (per stored node, valid where node_hint_stamp is that
  // tick) under the per-slot forces it used. The next tick's first evaluation adds only C * (change of force).
  std::vector<Eigen::Vector3d> node_u;
  std::array<Eigen::Vector3d, kMaxSlots> slot_force_last{};
  std::array<std::uint32_t, kMaxSlots> slot_node_last{};
  bool u_valid = false;
  // The factor w_mat holds: of the rows of the first fact_points points (kept from tick to tick while they do not
  // change: a sticky press that holds its set reuses it whole), symmetric (Cholesky), with diagonal shift fact_eps.
  int fact_points = 0;
  bool fact_symmetric = false;
  double fact_eps = 0;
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

  /// Clears every point (tools released). RT-safe.
  static void reset(ContactState* s) noexcept;

 private:
  const ContactModel& model_;
  ContactConfig config_;
  std::array<ToolSpec, kMaxTools> tools_{};
  int num_tools_ = 0;
};

}  // namespace tensorhap::rt
