#include "tensorhap/canopen/pdo.h"

#include <stdexcept>
#include <string>

namespace tensorhap::canopen {

PdoCodec::PdoCodec(const PdoCodecConfig& config) : config_(config) {
  if (!cob::valid_node_id(config.node_id))
    throw std::invalid_argument("PdoCodecConfig.node_id must be 1..127, got " + std::to_string(config.node_id));
}

CanFrame PdoCodec::pack_command(const DriveCommand& command) const noexcept {
  CanFrame f = make_frame(cob::rpdo(1, config_.node_id), pdo_map::kRpdo1Length);
  put_u16(&f.data[0], command.controlword);
  put_i16(&f.data[2], command.target_torque_per_mille);
  return f;
}

PdoResult PdoCodec::decode_feedback(const CanFrame& frame, DriveFeedback& feedback) const noexcept {
  if (frame.id == cob::tpdo(1, config_.node_id)) {
    if (frame.len != pdo_map::kTpdo1Length) return PdoResult::kBadLength;
    feedback.statusword = get_u16(&frame.data[0]);
    feedback.position_counts = get_i32(&frame.data[2]);
    return PdoResult::kTpdo1;
  }
  if (frame.id == cob::tpdo(2, config_.node_id)) {
    if (frame.len != tpdo2_length()) return PdoResult::kBadLength;
    feedback.velocity_counts_s = get_i32(&frame.data[0]);
    if (config_.torque_actual_mapped) feedback.torque_actual_per_mille = get_i16(&frame.data[4]);
    return PdoResult::kTpdo2;
  }
  return PdoResult::kNotMine;
}

PdoResult PdoCodec::decode_command(const CanFrame& frame, DriveCommand& command) const noexcept {
  if (frame.id != cob::rpdo(1, config_.node_id)) return PdoResult::kNotMine;
  if (frame.len != pdo_map::kRpdo1Length) return PdoResult::kBadLength;
  command.controlword = get_u16(&frame.data[0]);
  command.target_torque_per_mille = get_i16(&frame.data[2]);
  return PdoResult::kRpdo1;
}

CanFrame PdoCodec::pack_tpdo1(const DriveFeedback& feedback) const noexcept {
  CanFrame f = make_frame(cob::tpdo(1, config_.node_id), pdo_map::kTpdo1Length);
  put_u16(&f.data[0], feedback.statusword);
  put_i32(&f.data[2], feedback.position_counts);
  return f;
}

CanFrame PdoCodec::pack_tpdo2(const DriveFeedback& feedback) const noexcept {
  CanFrame f = make_frame(cob::tpdo(2, config_.node_id), tpdo2_length());
  put_i32(&f.data[0], feedback.velocity_counts_s);
  if (config_.torque_actual_mapped) put_i16(&f.data[4], feedback.torque_actual_per_mille);
  return f;
}

}  // namespace tensorhap::canopen
