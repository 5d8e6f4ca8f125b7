// One tick of the contact solver (ContactSolver::step): the algorithm, over the units it uses. Private to
// rt/contact.
//
// A tick, in order:
//   1. tools: the hand's pose (what step() was given) and the proxy (where the coupling spring puts the tool, from
//      last tick's force); points of tools that went away leave;
//   2. broad phase: the triangles and touchable nodes near each tool (broad_phase.h), the near-node table;
//   3. rows: every point's rows for this tick (held: its three axes and where it is held; one-row: its push
//      direction and the tool's depth along it), entry depths brought down by their schedule;
//   4. passes, until nothing changes (at most max_iterations): solve by refinement against the exact operator
//      (inverse.h), forces; near nodes' displacements (blocks.h, skipped when provably outside every tool); nodes
//      and footprint samples inside a tool join at zero force; pulling points leave; held points outside their
//      friction cone slide along the tool (return mapping); one-row points off the curved tool are re-linearized;
//   5. the inverse is refreshed if the rows drifted from it; outputs.
// Every step is counted against the budget; when the next would exceed it, the tick ends with what it has.
#pragma once

#include <array>
#include <span>

#include "tensorhap/rt/contact.h"

namespace tensorhap::rt::detail {

struct StepInputs {
  const ContactModel& model;
  const ContactConfig& config;  ///< max_points resolved (> 0)
  const std::array<ToolSpec, kMaxTools>& tools;
  const std::array<bool, kMaxTools>& samples_on;  ///< per tool: footprint samples
  int num_tools;
};

void run_step(const StepInputs& in, std::span<const ToolPose> poses, ContactState* s) noexcept;

}  // namespace tensorhap::rt::detail
