// Shared helpers for the rigsim tests: a node on a little in-memory bus, and master-side SDO transfers run with
// the master core's own SdoClient (drivers/canopen), so the two sides are tested against each other.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <functional>
#include <memory>
#include <utility>
#include <vector>

#include "tensorhap/canopen/can_frame.h"
#include "tensorhap/canopen/nmt.h"
#include "tensorhap/canopen/object_dictionary.h"
#include "tensorhap/canopen/sdo_client.h"
#include "tensorhap/rigsim/drive_node.h"
#include "tensorhap/rigsim/outbox.h"
#include "tensorhap/rigsim/rig_simulation.h"
#include "tensorhap/rt/device.h"

namespace tensorhap::rigsim::test {

using canopen::CanFrame;

inline constexpr std::int64_t kT0 = 1'000'000'000'000;  // an arbitrary CLOCK_MONOTONIC-like start, ns
inline constexpr std::int64_t kMs = 1'000'000;

/// Everything in the outbox, oldest first (error frames included).
inline std::vector<OutFrame> drain(Outbox& box) {
  std::vector<OutFrame> out;
  OutFrame f;
  while (box.pop(f)) out.push_back(f);
  return out;
}

inline std::vector<CanFrame> frames_with_id(const std::vector<OutFrame>& v, std::uint32_t id) {
  std::vector<CanFrame> out;
  for (const OutFrame& f : v)
    if (!f.error_frame && f.frame.id == id) out.push_back(f.frame);
  return out;
}

inline CanFrame nmt(canopen::NmtCommand c, std::uint8_t node) {
  CanFrame f{};
  canopen::make_nmt_frame(c, node, f);
  return f;
}

/// One node and its outbox.
struct NodeBench {
  explicit NodeBench(const DriveNodeConfig& c) : node(c) {}
  DriveNode node;
  Outbox box{256};
  std::int64_t t = kT0;

  void power_on() { node.power_on(t, box); }
  void send(const CanFrame& f) { node.on_frame(f, t, box); }
  void poll() { node.poll(t, box); }
  std::vector<OutFrame> take() { return drain(box); }
};

/// Runs one SDO transfer between a master SdoClient and the node; returns the client's result. Time advances
/// 100 us per frame exchanged.
inline canopen::SdoResult run_sdo(NodeBench& b, canopen::SdoClient& client, canopen::SdoEvent first,
                                  const CanFrame& first_frame) {
  using canopen::SdoEvent;
  CanFrame req = first_frame;
  SdoEvent e = first;
  for (int guard = 0; guard < 200 && canopen::must_send(e); ++guard) {
    b.t += 100'000;
    b.send(req);
    e = SdoEvent::kNone;
    OutFrame f;
    while (b.box.pop(f)) {  // no vector: this runs inside NoAllocScope too
      if (f.frame.id != canopen::cob::sdo_tx(b.node.node_id())) continue;
      e = client.on_frame(f.frame, b.t / 1000, req);
    }
    if (e == SdoEvent::kNone) break;
  }
  return client.result();
}

inline canopen::SdoResult sdo_download(NodeBench& b, std::uint16_t index, std::uint8_t sub, const void* data,
                                       std::size_t n) {
  canopen::SdoClient client({b.node.node_id(), 500000});
  CanFrame out{};
  const auto e = client.start_download(index, sub, static_cast<const std::uint8_t*>(data), n, b.t / 1000, out);
  return run_sdo(b, client, e, out);
}

template <typename T>
canopen::SdoResult sdo_write(NodeBench& b, std::uint16_t index, std::uint8_t sub, T value) {
  return sdo_download(b, index, sub, &value, sizeof value);
}

inline canopen::SdoResult sdo_upload(NodeBench& b, std::uint16_t index, std::uint8_t sub, std::uint8_t* buffer,
                                     std::size_t capacity) {
  canopen::SdoClient client({b.node.node_id(), 500000});
  CanFrame out{};
  const auto e = client.start_upload(index, sub, buffer, capacity, b.t / 1000, out);
  return run_sdo(b, client, e, out);
}

template <typename T>
T sdo_read(NodeBench& b, std::uint16_t index, std::uint8_t sub) {
  std::uint8_t buf[64] = {};
  const canopen::SdoResult r = sdo_upload(b, index, sub, buf, sizeof buf);
  EXPECT_EQ(r.outcome, canopen::SdoOutcome::kOk) << std::hex << index << ":" << int(sub) << " abort 0x" << r.abort_code;
  EXPECT_EQ(r.bytes, sizeof(T)) << std::hex << index << ":" << int(sub);
  T v{};
  std::memcpy(&v, buf, sizeof v);
  return v;
}

/// A RigSimulation on the default Phantom with a master-side SDO helper. Joint scaling: 4000 counts per motor rev,
/// the device's own gears and directions (so a drive's motor torque is the sim's motor torque).
struct RigBench {
  static RigSimulationConfig default_config(const rt::Device& d) { return default_rig_simulation_config(d); }
  explicit RigBench(std::function<void(const rt::Device&, drivers::SimRigConfig&, RigSimulationConfig&)> edit = {})
      : device(rt::make_device(rt::default_phantom_config())) {
    drivers::SimRigConfig sc = drivers::default_sim_config(rt::DeviceKind::kPhantom);
    RigSimulationConfig rc = default_rig_simulation_config(*device);
    if (edit) edit(*device, sc, rc);
    sim = std::make_unique<RigSimulation>(*device, std::move(sc), std::move(rc));
  }
  std::unique_ptr<rt::Device> device;
  std::unique_ptr<RigSimulation> sim;
  std::int64_t t = kT0;

  void start() { sim->start(t); }
  void send(const CanFrame& f) { sim->on_frame(f, t); }
  void poll() { sim->poll(t); }
  std::vector<OutFrame> take() { return drain(sim->outbox()); }

  canopen::SdoResult sdo(std::uint8_t node, bool upload, std::uint16_t index, std::uint8_t sub, std::uint8_t* data,
                         std::size_t n) {
    using canopen::SdoEvent;
    canopen::SdoClient client({node, 500000});
    CanFrame req{};
    SdoEvent e = upload ? client.start_upload(index, sub, data, n, t / 1000, req)
                        : client.start_download(index, sub, data, n, t / 1000, req);
    for (int guard = 0; guard < 200 && canopen::must_send(e); ++guard) {
      t += 100'000;
      send(req);
      e = SdoEvent::kNone;
      OutFrame f;
      while (sim->outbox().pop(f))
        if (f.frame.id == canopen::cob::sdo_tx(node)) e = client.on_frame(f.frame, t / 1000, req);
      if (e == SdoEvent::kNone) break;
    }
    return client.result();
  }
  template <typename T>
  bool write(std::uint8_t node, std::uint16_t index, std::uint8_t sub, T value) {
    const canopen::SdoResult r = sdo(node, false, index, sub, reinterpret_cast<std::uint8_t*>(&value), sizeof value);
    EXPECT_EQ(r.outcome, canopen::SdoOutcome::kOk)
        << "node " << int(node) << " " << std::hex << index << ":" << int(sub) << " abort 0x" << r.abort_code;
    return r.outcome == canopen::SdoOutcome::kOk;
  }
  template <typename T>
  T read(std::uint8_t node, std::uint16_t index, std::uint8_t sub) {
    T v{};
    const canopen::SdoResult r = sdo(node, true, index, sub, reinterpret_cast<std::uint8_t*>(&v), sizeof v);
    EXPECT_EQ(r.outcome, canopen::SdoOutcome::kOk);
    return v;
  }
};

}  // namespace tensorhap::rigsim::test
