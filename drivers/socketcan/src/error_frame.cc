#include "tensorhap/socketcan/error_frame.h"

#include <linux/can.h>
#include <linux/can/error.h>

#include <cstdio>

namespace tensorhap::socketcan {

bool decode_error_frame(std::uint32_t raw_id, const std::uint8_t* data, std::uint8_t len, ErrorFrame* out) noexcept {
  if ((raw_id & CAN_ERR_FLAG) == 0) return false;
  std::uint8_t d[8] = {};
  for (std::uint8_t i = 0; i < len && i < 8; ++i) d[i] = data[i];
  ErrorFrame e;
  e.classes = raw_id & CAN_ERR_MASK;
  e.lost_arbitration_bit = d[0];
  e.controller = d[1];
  e.protocol_type = d[2];
  e.protocol_location = d[3];
  e.transceiver = d[4];
  e.has_error_counts = (e.classes & CAN_ERR_CNT) != 0;
  e.tx_error_count = d[6];
  e.rx_error_count = d[7];
  *out = e;
  return true;
}

namespace {

void append_bits(std::string& s, std::uint32_t bits, const std::pair<std::uint32_t, const char*>* names, int n) {
  bool first = true;
  for (int i = 0; i < n; ++i) {
    if ((bits & names[i].first) == 0) continue;
    s += first ? "" : ", ";
    s += names[i].second;
    first = false;
  }
  if (first) s += "unspecified";
}

std::string hex2(unsigned v) {
  char buf[8];
  std::snprintf(buf, sizeof buf, "0x%02X", v & 0xFFU);
  return buf;
}

}  // namespace

std::string describe_error_frame(const ErrorFrame& e) {
  static const std::pair<std::uint32_t, const char*> kCtrl[] = {
      {CAN_ERR_CRTL_RX_OVERFLOW, "rx overflow"},    {CAN_ERR_CRTL_TX_OVERFLOW, "tx overflow"},
      {CAN_ERR_CRTL_RX_WARNING, "rx warning"},      {CAN_ERR_CRTL_TX_WARNING, "tx warning"},
      {CAN_ERR_CRTL_RX_PASSIVE, "rx passive"},      {CAN_ERR_CRTL_TX_PASSIVE, "tx passive"},
      {CAN_ERR_CRTL_ACTIVE, "back to error active"}};
  static const std::pair<std::uint32_t, const char*> kProt[] = {{CAN_ERR_PROT_BIT, "bit error"},
                                                                {CAN_ERR_PROT_FORM, "form error"},
                                                                {CAN_ERR_PROT_STUFF, "stuff error"},
                                                                {CAN_ERR_PROT_BIT0, "cannot send dominant bit"},
                                                                {CAN_ERR_PROT_BIT1, "cannot send recessive bit"},
                                                                {CAN_ERR_PROT_OVERLOAD, "bus overload"},
                                                                {CAN_ERR_PROT_ACTIVE, "active error announcement"},
                                                                {CAN_ERR_PROT_TX, "on transmission"}};
  std::string s;
  auto part = [&s](const char* text) {
    if (!s.empty()) s += "; ";
    s += text;
  };
  if (e.has(CAN_ERR_TX_TIMEOUT)) part("tx timeout");
  if (e.has(CAN_ERR_LOSTARB)) {
    part("lost arbitration");
    if (e.lost_arbitration_bit != 0) s += " at bit " + std::to_string(e.lost_arbitration_bit);
  }
  if (e.has(CAN_ERR_CRTL)) {
    part("controller: ");
    append_bits(s, e.controller, kCtrl, static_cast<int>(std::size(kCtrl)));
  }
  if (e.has(CAN_ERR_PROT)) {
    part("protocol: ");
    append_bits(s, e.protocol_type, kProt, static_cast<int>(std::size(kProt)));
    if (e.protocol_location != 0) s += " at location " + hex2(e.protocol_location);
  }
  if (e.has(CAN_ERR_TRX)) part(("transceiver " + hex2(e.transceiver)).c_str());
  if (e.has(CAN_ERR_ACK)) part("no ACK");
  if (e.has(CAN_ERR_BUSOFF)) part("bus-off");
  if (e.has(CAN_ERR_BUSERROR)) part("bus error");
  if (e.has(CAN_ERR_RESTARTED)) part("controller restarted");
  if (e.has_error_counts) {
    part(("error counters tx " + std::to_string(e.tx_error_count) + " rx " + std::to_string(e.rx_error_count)).c_str());
  }
  if (s.empty()) s = "error frame without a class";
  return s;
}

}  // namespace tensorhap::socketcan
