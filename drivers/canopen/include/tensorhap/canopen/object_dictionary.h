// Object dictionary indices the master reads and writes (CiA 301 communication profile, CiA 402 drive profile), the
// value encodings of the composite entries, and the predefined connection set's COB-IDs (CiA 301 7.3.5).
// Everything is constexpr; nothing here allocates or throws.
#pragma once

#include <cstdint>

namespace tensorhap::canopen {

namespace od {
// ---- CiA 301 communication profile ----
inline constexpr std::uint16_t kErrorRegister = 0x1001;          ///< u8, bit meanings in emcy.h
inline constexpr std::uint16_t kConsumerHeartbeatTime = 0x1016;  ///< u32 array: node-ID << 16 | time in ms
inline constexpr std::uint16_t kProducerHeartbeatTime = 0x1017;  ///< u16, ms; 0 disables
inline constexpr std::uint16_t kRpdoCommunication1 = 0x1400;     ///< .. 0x1403 for RPDO1..4
inline constexpr std::uint16_t kRpdoMapping1 = 0x1600;           ///< .. 0x1603
inline constexpr std::uint16_t kTpdoCommunication1 = 0x1800;     ///< .. 0x1803
inline constexpr std::uint16_t kTpdoMapping1 = 0x1A00;           ///< .. 0x1A03

// PDO communication parameter sub-indices (0x1400.., 0x1800..).
inline constexpr std::uint8_t kPdoSubCobId = 1;                 ///< u32; bit 31 set = PDO not valid
inline constexpr std::uint8_t kPdoSubTransmissionType = 2;      ///< u8; 1..240 = synchronous, every n-th SYNC
inline constexpr std::uint8_t kPdoSubInhibitTime = 3;           ///< u16, 100 us units (TPDO only)
inline constexpr std::uint8_t kPdoSubEventTimer = 5;            ///< u16, ms
inline constexpr std::uint32_t kPdoCobIdInvalid = 0x80000000U;  ///< bit 31 of the COB-ID entry
inline constexpr std::uint32_t kPdoCobIdNoRtr = 0x40000000U;    ///< bit 30 (TPDO): no RTR allowed
inline constexpr std::uint8_t kTransmissionSyncEvery1 = 1;      ///< synchronous, after every SYNC
// PDO mapping sub 0 = number of mapped objects (write 0 before changing entries, then the count: CiA 301 7.5.2.36).
inline constexpr std::uint8_t kPdoSubMappingCount = 0;

// ---- CiA 402 drive profile ----
inline constexpr std::uint16_t kAbortConnectionOptionCode = 0x6007;  ///< i16, reaction to loss of communication
inline constexpr std::uint16_t kQuickStopOptionCode = 0x605A;        ///< i16
inline constexpr std::uint16_t kFaultReactionOptionCode = 0x605E;    ///< i16
inline constexpr std::uint16_t kControlword = 0x6040;                ///< u16
inline constexpr std::uint16_t kStatusword = 0x6041;                 ///< u16
inline constexpr std::uint16_t kModesOfOperation = 0x6060;           ///< i8
inline constexpr std::uint16_t kModesOfOperationDisplay = 0x6061;    ///< i8
inline constexpr std::uint16_t kPositionActualValue = 0x6064;        ///< i32, position units (encoder counts)
inline constexpr std::uint16_t kVelocityActualValue = 0x606C;        ///< i32, velocity units (counts/s)
inline constexpr std::uint16_t kTargetTorque = 0x6071;               ///< i16, per mille of 0x6076
inline constexpr std::uint16_t kMaxTorque = 0x6072;                  ///< u16, per mille of 0x6076
inline constexpr std::uint16_t kMotorRatedTorque = 0x6076;           ///< u32, mN m
inline constexpr std::uint16_t kTorqueActualValue = 0x6077;          ///< i16, per mille of 0x6076
inline constexpr std::uint16_t kInterpolationTimePeriod = 0x60C2;    ///< record: sub 1 u8 value, sub 2 i8 index

inline constexpr std::int8_t kModeCyclicSynchronousTorque = 10;  ///< 0x6060 value for CST
inline constexpr std::uint8_t kInterpolationSubValue = 1;        ///< period = value * 10^index s
inline constexpr std::uint8_t kInterpolationSubIndex = 2;

/// Communication / mapping parameter index of PDO n (1..4).
constexpr std::uint16_t rpdo_communication(int n) noexcept {
  return static_cast<std::uint16_t>(kRpdoCommunication1 + n - 1);
}
constexpr std::uint16_t rpdo_mapping(int n) noexcept { return static_cast<std::uint16_t>(kRpdoMapping1 + n - 1); }
constexpr std::uint16_t tpdo_communication(int n) noexcept {
  return static_cast<std::uint16_t>(kTpdoCommunication1 + n - 1);
}
constexpr std::uint16_t tpdo_mapping(int n) noexcept { return static_cast<std::uint16_t>(kTpdoMapping1 + n - 1); }

/// A PDO mapping entry (CiA 301 7.5.2.36): index in bits 31..16, sub-index 15..8, length in BITS 7..0.
constexpr std::uint32_t pdo_mapping_entry(std::uint16_t index, std::uint8_t sub, std::uint8_t bits) noexcept {
  return (static_cast<std::uint32_t>(index) << 16) | (static_cast<std::uint32_t>(sub) << 8) | bits;
}

/// A consumer heartbeat time entry of 0x1016 (CiA 301 7.5.2.23): node-ID in bits 23..16, time in ms in 15..0.
constexpr std::uint32_t consumer_heartbeat_entry(std::uint8_t node_id, std::uint16_t time_ms) noexcept {
  return (static_cast<std::uint32_t>(node_id) << 16) | time_ms;
}

struct InterpolationPeriod {
  std::uint8_t value = 0;  ///< 0x60C2 sub 1
  std::int8_t index = 0;   ///< 0x60C2 sub 2: period = value * 10^index s
};

/// Encodes a period (us, > 0) for 0x60C2 exactly, preferring ms (index -3), then -4, -5, -6, -2, -1, 0: drives
/// commonly support only a few indices and ms is the most common. False when no exact encoding with value <= 255
/// exists (333 us: 333 > 255 at index -6). RT-safe.
constexpr bool interpolation_period(std::int64_t period_us, InterpolationPeriod& out) noexcept {
  if (period_us <= 0) return false;
  constexpr std::int8_t kOrder[] = {-3, -4, -5, -6, -2, -1, 0};
  for (std::int8_t idx : kOrder) {
    std::int64_t unit_us = 1;  // 10^(idx + 6)
    for (int i = 0; i < idx + 6; ++i) unit_us *= 10;
    if (period_us % unit_us == 0 && period_us / unit_us <= 255) {
      out.value = static_cast<std::uint8_t>(period_us / unit_us);
      out.index = idx;
      return true;
    }
  }
  return false;
}
}  // namespace od

namespace cob {
// Predefined connection set (CiA 301 7.3.5): function code in the 4 high bits of the 11-bit id, node-ID in the low 7.
inline constexpr std::uint32_t kNmtId = 0x000;
inline constexpr std::uint32_t kSyncId = 0x080;
inline constexpr std::uint32_t kEmcyBase = 0x080;
inline constexpr std::uint32_t kSdoTxBase = 0x580;  ///< server -> client (the drive's response)
inline constexpr std::uint32_t kSdoRxBase = 0x600;  ///< client -> server (the master's request)
inline constexpr std::uint32_t kHeartbeatBase = 0x700;

/// Node-IDs 1..127 are valid for a device; 0 only addresses "all nodes" in NMT.
constexpr bool valid_node_id(unsigned node) noexcept { return node >= 1 && node <= 127; }

constexpr std::uint32_t emcy(std::uint8_t node) noexcept { return kEmcyBase + node; }
/// TPDO n (1..4) of a node: 0x180, 0x280, 0x380, 0x480 + node (the drive transmits).
constexpr std::uint32_t tpdo(int n, std::uint8_t node) noexcept {
  return 0x180U + 0x100U * static_cast<std::uint32_t>(n - 1) + node;
}
/// RPDO n (1..4) of a node: 0x200, 0x300, 0x400, 0x500 + node (the drive receives).
constexpr std::uint32_t rpdo(int n, std::uint8_t node) noexcept {
  return 0x200U + 0x100U * static_cast<std::uint32_t>(n - 1) + node;
}
constexpr std::uint32_t sdo_tx(std::uint8_t node) noexcept { return kSdoTxBase + node; }
constexpr std::uint32_t sdo_rx(std::uint8_t node) noexcept { return kSdoRxBase + node; }
constexpr std::uint32_t heartbeat(std::uint8_t node) noexcept { return kHeartbeatBase + node; }

enum class Function : std::uint8_t {
  kNmt,
  kSync,
  kEmcy,
  kTime,
  kTpdo1,
  kRpdo1,
  kTpdo2,
  kRpdo2,
  kTpdo3,
  kRpdo3,
  kTpdo4,
  kRpdo4,
  kSdoTx,
  kSdoRx,
  kHeartbeat,
  kUnknown,  ///< ids outside the predefined set (e.g. 0x780.., LSS 0x7E4/0x7E5) or > 0x7FF
};

struct Decoded {
  Function function;
  std::uint8_t node;  ///< 0 for NMT, SYNC, TIME and unknown ids
};

/// Which predefined-connection-set object an id is. RT-safe.
constexpr Decoded classify(std::uint32_t id) noexcept {
  if (id > 0x7FFU) return {Function::kUnknown, 0};
  const auto node = static_cast<std::uint8_t>(id & 0x7FU);
  const std::uint32_t fc = id >> 7;
  if (id == kNmtId) return {Function::kNmt, 0};
  if (id == kSyncId) return {Function::kSync, 0};
  if (id == 0x100U) return {Function::kTime, 0};
  if (node == 0) return {Function::kUnknown, 0};
  switch (fc) {
    case 0x1:
      return {Function::kEmcy, node};
    case 0x3:
      return {Function::kTpdo1, node};
    case 0x4:
      return {Function::kRpdo1, node};
    case 0x5:
      return {Function::kTpdo2, node};
    case 0x6:
      return {Function::kRpdo2, node};
    case 0x7:
      return {Function::kTpdo3, node};
    case 0x8:
      return {Function::kRpdo3, node};
    case 0x9:
      return {Function::kTpdo4, node};
    case 0xA:
      return {Function::kRpdo4, node};
    case 0xB:
      return {Function::kSdoTx, node};
    case 0xC:
      return {Function::kSdoRx, node};
    case 0xE:
      return {Function::kHeartbeat, node};
    default:
      return {Function::kUnknown, 0};
  }
}
}  // namespace cob

}  // namespace tensorhap::canopen
