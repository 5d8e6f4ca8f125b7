#include "tensorhap/canopen/emcy.h"

#include "tensorhap/canopen/object_dictionary.h"

namespace tensorhap::canopen {

EmcyResult decode_emcy(const CanFrame& frame, Emcy& out) noexcept {
  const cob::Decoded d = cob::classify(frame.id);
  if (d.function != cob::Function::kEmcy) return EmcyResult::kNotEmcy;
  if (frame.len != 8) return EmcyResult::kBadLength;
  out.node = d.node;
  out.error_code = get_u16(&frame.data[0]);
  out.error_register = frame.data[2];
  for (int i = 0; i < 5; ++i) out.manufacturer[i] = frame.data[3 + i];
  return EmcyResult::kOk;
}

CanFrame make_emcy_frame(std::uint8_t node, std::uint16_t error_code, std::uint8_t error_register,
                         const std::uint8_t manufacturer[5]) noexcept {
  CanFrame f = make_frame(cob::emcy(node), 8);
  put_u16(&f.data[0], error_code);
  f.data[2] = error_register;
  for (int i = 0; i < 5; ++i) f.data[3 + i] = manufacturer[i];
  return f;
}

const char* emcy_error_text(std::uint16_t code) noexcept {
  // Exact codes first (CiA 301 table 21, CiA 402 drive codes), then the classes by their high digits.
  switch (code) {
    case 0x0000:
      return "error reset or no error";
    case 0x1000:
      return "generic error";
    case 0x2310:
      return "continuous over-current (output)";
    case 0x3210:
      return "DC link over-voltage";
    case 0x3220:
      return "DC link under-voltage";
    case 0x7300:
      return "sensor";
    case 0x8110:
      return "CAN overrun (objects lost)";
    case 0x8120:
      return "CAN in error passive mode";
    case 0x8130:
      return "life guard error or heartbeat error";
    case 0x8140:
      return "recovered from bus off";
    case 0x8150:
      return "CAN-ID collision";
    case 0x8210:
      return "PDO not processed due to length error";
    case 0x8220:
      return "PDO length exceeded";
    case 0x8240:
      return "unexpected SYNC data length";
    case 0x8250:
      return "RPDO timeout";
    default:
      break;
  }
  switch (code & 0xFF00U) {
    case 0x2100:
      return "current, device input side";
    case 0x2200:
      return "current inside the device";
    case 0x2300:
      return "current, device output side";
    case 0x3100:
      return "mains voltage";
    case 0x3200:
      return "voltage inside the device";
    case 0x3300:
      return "output voltage";
    case 0x4100:
      return "ambient temperature";
    case 0x4200:
      return "device temperature";
    case 0x6100:
      return "internal software";
    case 0x6200:
      return "user software";
    case 0x6300:
      return "data set";
    case 0x8100:
      return "communication";
    case 0x8200:
      return "protocol error";
    case 0xFF00:
      return "device specific";
    default:
      break;
  }
  switch (code & 0xF000U) {
    case 0x1000:
      return "generic error";
    case 0x2000:
      return "current";
    case 0x3000:
      return "voltage";
    case 0x4000:
      return "temperature";
    case 0x5000:
      return "device hardware";
    case 0x6000:
      return "device software";
    case 0x7000:
      return "additional modules";
    case 0x8000:
      return "monitoring";
    case 0x9000:
      return "external error";
    case 0xF000:
      return "additional functions";
    default:
      return "unknown error code";
  }
}

}  // namespace tensorhap::canopen
