// COB-IDs of the predefined connection set and the composite OD encodings, against CiA 301.
#include "tensorhap/canopen/object_dictionary.h"

#include <gtest/gtest.h>

namespace tensorhap::canopen {
namespace {

TEST(CobId, PredefinedConnectionSetForNode5) {
  // CiA 301 7.3.5 table 43: function code << 7 | node-ID.
  EXPECT_EQ(cob::kNmtId, 0x000U);
  EXPECT_EQ(cob::kSyncId, 0x080U);
  EXPECT_EQ(cob::emcy(5), 0x085U);
  EXPECT_EQ(cob::tpdo(1, 5), 0x185U);
  EXPECT_EQ(cob::rpdo(1, 5), 0x205U);
  EXPECT_EQ(cob::tpdo(2, 5), 0x285U);
  EXPECT_EQ(cob::rpdo(2, 5), 0x305U);
  EXPECT_EQ(cob::tpdo(3, 5), 0x385U);
  EXPECT_EQ(cob::rpdo(3, 5), 0x405U);
  EXPECT_EQ(cob::tpdo(4, 5), 0x485U);
  EXPECT_EQ(cob::rpdo(4, 5), 0x505U);
  EXPECT_EQ(cob::sdo_tx(5), 0x585U);
  EXPECT_EQ(cob::sdo_rx(5), 0x605U);
  EXPECT_EQ(cob::heartbeat(5), 0x705U);
  EXPECT_EQ(cob::heartbeat(127), 0x77FU);
}

TEST(CobId, ClassifyRoundTripsEveryNodeAndFunction) {
  for (unsigned n = 1; n <= 127; ++n) {
    const auto node = static_cast<std::uint8_t>(n);
    struct Case {
      std::uint32_t id;
      cob::Function f;
    };
    const Case cases[] = {
        {cob::emcy(node), cob::Function::kEmcy},     {cob::tpdo(1, node), cob::Function::kTpdo1},
        {cob::tpdo(2, node), cob::Function::kTpdo2}, {cob::tpdo(3, node), cob::Function::kTpdo3},
        {cob::tpdo(4, node), cob::Function::kTpdo4}, {cob::rpdo(1, node), cob::Function::kRpdo1},
        {cob::rpdo(2, node), cob::Function::kRpdo2}, {cob::rpdo(3, node), cob::Function::kRpdo3},
        {cob::rpdo(4, node), cob::Function::kRpdo4}, {cob::sdo_tx(node), cob::Function::kSdoTx},
        {cob::sdo_rx(node), cob::Function::kSdoRx},  {cob::heartbeat(node), cob::Function::kHeartbeat}};
    for (const Case& c : cases) {
      const cob::Decoded d = cob::classify(c.id);
      EXPECT_EQ(d.function, c.f) << std::hex << c.id;
      EXPECT_EQ(d.node, node) << std::hex << c.id;
    }
  }
}

TEST(CobId, ClassifySpecialAndUnknownIds) {
  EXPECT_EQ(cob::classify(0x000).function, cob::Function::kNmt);
  EXPECT_EQ(cob::classify(0x080).function, cob::Function::kSync);  // not EMCY of node 0
  EXPECT_EQ(cob::classify(0x100).function, cob::Function::kTime);
  EXPECT_EQ(cob::classify(0x700).function, cob::Function::kUnknown);  // heartbeat of node 0 does not exist
  EXPECT_EQ(cob::classify(0x7E5).function, cob::Function::kUnknown);  // LSS
  EXPECT_EQ(cob::classify(0x001).function, cob::Function::kUnknown);
  EXPECT_EQ(cob::classify(0x800).function, cob::Function::kUnknown);  // beyond 11 bits
  EXPECT_FALSE(cob::valid_node_id(0));
  EXPECT_TRUE(cob::valid_node_id(1));
  EXPECT_TRUE(cob::valid_node_id(127));
  EXPECT_FALSE(cob::valid_node_id(128));
}

TEST(ObjectDictionary, IndicesNamedInIssue4) {
  EXPECT_EQ(od::kConsumerHeartbeatTime, 0x1016);
  EXPECT_EQ(od::kProducerHeartbeatTime, 0x1017);
  EXPECT_EQ(od::kAbortConnectionOptionCode, 0x6007);
  EXPECT_EQ(od::kQuickStopOptionCode, 0x605A);
  EXPECT_EQ(od::kFaultReactionOptionCode, 0x605E);
  EXPECT_EQ(od::kControlword, 0x6040);
  EXPECT_EQ(od::kStatusword, 0x6041);
  EXPECT_EQ(od::kModesOfOperation, 0x6060);
  EXPECT_EQ(od::kPositionActualValue, 0x6064);
  EXPECT_EQ(od::kVelocityActualValue, 0x606C);
  EXPECT_EQ(od::kTargetTorque, 0x6071);
  EXPECT_EQ(od::kMaxTorque, 0x6072);
  EXPECT_EQ(od::kMotorRatedTorque, 0x6076);
  EXPECT_EQ(od::kTorqueActualValue, 0x6077);
  EXPECT_EQ(od::kInterpolationTimePeriod, 0x60C2);
  EXPECT_EQ(od::kModeCyclicSynchronousTorque, 10);
  EXPECT_EQ(od::rpdo_communication(1), 0x1400);
  EXPECT_EQ(od::rpdo_communication(4), 0x1403);
  EXPECT_EQ(od::rpdo_mapping(1), 0x1600);
  EXPECT_EQ(od::tpdo_communication(2), 0x1801);
  EXPECT_EQ(od::tpdo_mapping(1), 0x1A00);
  EXPECT_EQ(od::tpdo_mapping(4), 0x1A03);
}

TEST(ObjectDictionary, CompositeEntryEncodings) {
  // CiA 301 7.5.2.36: mapping entry = index (31..16) | sub-index (15..8) | length in bits (7..0).
  EXPECT_EQ(od::pdo_mapping_entry(0x6040, 0x00, 16), 0x60400010U);
  EXPECT_EQ(od::pdo_mapping_entry(0x6064, 0x00, 32), 0x60640020U);
  EXPECT_EQ(od::pdo_mapping_entry(0x60C2, 0x01, 8), 0x60C20108U);
  // CiA 301 7.5.2.23: consumer heartbeat entry = node-ID (23..16) | time in ms (15..0).
  EXPECT_EQ(od::consumer_heartbeat_entry(0x7F, 100), 0x007F0064U);
  EXPECT_EQ(od::kPdoCobIdInvalid, 0x80000000U);
}

TEST(ObjectDictionary, InterpolationPeriodEncoding) {
  // 0x60C2: period = sub1 (u8) * 10^sub2 (i8) seconds.
  od::InterpolationPeriod p;
  ASSERT_TRUE(od::interpolation_period(1000, p));  // 1 kHz loop: 1 * 10^-3 s
  EXPECT_EQ(p.value, 1);
  EXPECT_EQ(p.index, -3);
  ASSERT_TRUE(od::interpolation_period(4000, p));
  EXPECT_EQ(p.value, 4);
  EXPECT_EQ(p.index, -3);
  ASSERT_TRUE(od::interpolation_period(500, p));  // 5 * 10^-4 s
  EXPECT_EQ(p.value, 5);
  EXPECT_EQ(p.index, -4);
  ASSERT_TRUE(od::interpolation_period(250, p));  // 25 * 10^-5 s
  EXPECT_EQ(p.value, 25);
  EXPECT_EQ(p.index, -5);
  ASSERT_TRUE(od::interpolation_period(125, p));  // 125 * 10^-6 s
  EXPECT_EQ(p.value, 125);
  EXPECT_EQ(p.index, -6);
  ASSERT_TRUE(od::interpolation_period(300000, p));  // 300 ms > 255: 30 * 10^-2 s (-2 is tried before -1)
  EXPECT_EQ(p.value, 30);
  EXPECT_EQ(p.index, -2);
  EXPECT_FALSE(od::interpolation_period(333, p));
  EXPECT_FALSE(od::interpolation_period(0, p));
  EXPECT_FALSE(od::interpolation_period(-1000, p));
  static_assert([] {
    od::InterpolationPeriod q;
    return od::interpolation_period(2000, q) && q.value == 2 && q.index == -3;
  }());
}

}  // namespace
}  // namespace tensorhap::canopen
