// SocketCAN error frames (linux/can/error.h) decoded into plain fields. An error frame is a classic frame whose
// can_id has CAN_ERR_FLAG set; the other id bits are the error classes, the 8 data bytes the details.
#pragma once

#include <cstdint>
#include <string>

namespace tensorhap::socketcan {

struct ErrorFrame {
  std::uint32_t classes = 0;              ///< CAN_ERR_* class bits (can_id & CAN_ERR_MASK)
  std::uint8_t lost_arbitration_bit = 0;  ///< data[0], with CAN_ERR_LOSTARB (0 = unspecified)
  std::uint8_t controller = 0;            ///< data[1], CAN_ERR_CRTL_* bits, with CAN_ERR_CRTL
  std::uint8_t protocol_type = 0;         ///< data[2], CAN_ERR_PROT_* bits, with CAN_ERR_PROT
  std::uint8_t protocol_location = 0;     ///< data[3], CAN_ERR_PROT_LOC_*, with CAN_ERR_PROT
  std::uint8_t transceiver = 0;           ///< data[4], CAN_ERR_TRX_*, with CAN_ERR_TRX
  std::uint8_t tx_error_count = 0;        ///< data[6], valid when has_error_counts
  std::uint8_t rx_error_count = 0;        ///< data[7], valid when has_error_counts
  bool has_error_counts = false;          ///< CAN_ERR_CNT was set

  bool has(std::uint32_t error_class) const noexcept { return (classes & error_class) != 0; }
};

/// Decodes an error frame from its raw can_id and data (len bytes; missing bytes read as 0). Returns false and
/// leaves out untouched when raw_id has no CAN_ERR_FLAG. RT-safe.
bool decode_error_frame(std::uint32_t raw_id, const std::uint8_t* data, std::uint8_t len, ErrorFrame* out) noexcept;

/// One line for a log, e.g. "controller: tx passive, rx warning; error counters tx 130 rx 97". Not RT-safe.
std::string describe_error_frame(const ErrorFrame& e);

}  // namespace tensorhap::socketcan
