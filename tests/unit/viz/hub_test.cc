// Hub: the cache a late browser gets, and per-browser coalescing so a slow browser holds nothing up.
#include "tensorhap/viz/hub.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "test_messages.h"

namespace tensorhap::viz {
namespace {

using Kind = WireMessage::Kind;

template <class Msg>
void pub(Hub& hub, std::string_view channel, const Msg& m) {
  const auto b = test::encoded(m);
  ASSERT_TRUE(hub.publish(channel, b.data(), b.size(), 0, false));
}

// Everything in a browser's outbox, in sending order, as "kind[:patch|:tick]".
std::vector<std::string> drain(Hub& hub, Hub::ClientId id) {
  std::vector<std::string> out;
  while (MessagePtr m = hub.next(id)) {
    switch (m->kind) {
      case Kind::kHello:
        out.push_back("hello");
        break;
      case Kind::kLoad:
        out.push_back("load");
        break;
      case Kind::kRest:
        out.push_back("rest:" + std::to_string(m->patch));
        break;
      case Kind::kDisp:
        out.push_back("disp:" + std::to_string(m->patch));
        break;
      case Kind::kDraw:
        out.push_back("draw:" + std::to_string(nlohmann::json::parse(m->bytes)["tick"].get<int>()));
        break;
    }
  }
  EXPECT_FALSE(hub.has_pending(id));
  return out;
}

using V = std::vector<std::string>;

TEST(Hub, LateBrowserGetsTheWholePictureAtOnce) {
  Hub hub;
  pub(hub, kChannelLoad, test::load(1, 1));
  pub(hub, kChannelSurfaceRest, test::rest(1, 1, 0));
  pub(hub, kChannelSurfaceRest, test::rest(1, 1, 1));
  pub(hub, kChannelSurface, test::disp(1, 1, 1, 0.001f));
  pub(hub, kChannelDraw, test::draw(1, 1, 10));
  pub(hub, kChannelDraw, test::draw(1, 1, 11));
  const auto id = hub.add_client();
  EXPECT_EQ(drain(hub, id), (V{"hello", "load", "rest:0", "rest:1", "disp:1", "draw:11"}));
}

TEST(Hub, ConnectedBrowserGetsEachMessageInOrder) {
  Hub hub;
  const auto id = hub.add_client();
  EXPECT_EQ(drain(hub, id), (V{"hello"}));
  pub(hub, kChannelLoad, test::load(1, 1));
  pub(hub, kChannelSurfaceRest, test::rest(1, 1, 0));
  pub(hub, kChannelSurface, test::disp(1, 1, 0, 0.001f));
  pub(hub, kChannelDraw, test::draw(1, 1, 5));
  EXPECT_EQ(drain(hub, id), (V{"load", "rest:0", "disp:0", "draw:5"}));
}

TEST(Hub, SlowBrowserSeesOnlyTheNewestDrawAndDisplacementPerPatch) {
  Hub hub;
  pub(hub, kChannelLoad, test::load(1, 1));
  pub(hub, kChannelSurfaceRest, test::rest(1, 1, 0));
  pub(hub, kChannelSurfaceRest, test::rest(1, 1, 1));
  const auto fast = hub.add_client();
  const auto slow = hub.add_client();
  drain(hub, fast);
  drain(hub, slow);
  for (int i = 0; i < 100; ++i) {
    pub(hub, kChannelSurface, test::disp(1, 1, i % 2, 0.001f * static_cast<float>(i)));
    pub(hub, kChannelDraw, test::draw(1, 1, i));
    if (i % 10 == 9) {
      EXPECT_EQ(drain(hub, fast), (V{"disp:0", "disp:1", "draw:" + std::to_string(i)}));
    }
  }
  EXPECT_EQ(drain(hub, slow), (V{"disp:0", "disp:1", "draw:99"}));
  // The newest displacement of each patch survived, not the first.
  const HubStats s = hub.stats();
  EXPECT_EQ(s.draws_coalesced, 99u + 90u);
  EXPECT_GT(s.disps_coalesced, 0u);
  EXPECT_EQ(s.clients, 2u);
}

TEST(Hub, PeriodicLoadRepeatIsNotSentAgainButANewLoadIs) {
  Hub hub;
  pub(hub, kChannelLoad, test::load(1, 1));
  pub(hub, kChannelSurfaceRest, test::rest(1, 1, 0));
  const auto id = hub.add_client();
  drain(hub, id);
  auto again = test::rest(1, 1, 0);
  again.utime = 999;  // the bridge's repeat: a new timestamp, the same patch
  pub(hub, kChannelLoad, test::load(1, 1));
  pub(hub, kChannelSurfaceRest, again);
  EXPECT_EQ(drain(hub, id), V{});
  auto moved = again;
  moved.position[0][0] = 0.5f;  // same key but different content: sent (a bridge that forgot to bump load_seq)
  pub(hub, kChannelSurfaceRest, moved);
  EXPECT_EQ(drain(hub, id), V{"rest:0"});
  pub(hub, kChannelSurface, test::disp(1, 1, 0, 0.002f));  // pending when the surface changes
  pub(hub, kChannelLoad, test::load(1, 2, 1));
  pub(hub, kChannelSurfaceRest, test::rest(1, 2, 0));
  EXPECT_EQ(drain(hub, id), (V{"load", "rest:0"})) << "the old surface's displacement is dropped";
}

TEST(Hub, RestartedDaemonReplacesTheCache) {
  Hub hub;
  pub(hub, kChannelLoad, test::load(1, 1));
  pub(hub, kChannelSurfaceRest, test::rest(1, 1, 0));
  pub(hub, kChannelSurfaceRest, test::rest(1, 1, 1));
  pub(hub, kChannelSurface, test::disp(1, 1, 1, 0.001f));
  pub(hub, kChannelLoad, test::load(2, 1, 1));  // new generation, one patch
  pub(hub, kChannelSurfaceRest, test::rest(2, 1, 0));
  const auto id = hub.add_client();
  EXPECT_EQ(drain(hub, id), (V{"hello", "load", "rest:0"}));
}

TEST(Hub, PatchesBeforeTheirLoadAreKeptForIt) {
  Hub hub;
  const auto id = hub.add_client();
  drain(hub, id);
  pub(hub, kChannelSurfaceRest, test::rest(3, 1, 0));  // the gateway started between a load and its patches
  pub(hub, kChannelSurface, test::disp(3, 1, 0, 0.001f));
  EXPECT_EQ(drain(hub, id), V{}) << "no load yet: nothing the page could place";
  pub(hub, kChannelLoad, test::load(3, 1, 1));
  EXPECT_EQ(drain(hub, id), (V{"load", "rest:0", "disp:0"}));
}

TEST(Hub, StragglerOfAnOldLoadDoesNotEvictTheCurrentPatch) {
  Hub hub;
  pub(hub, kChannelLoad, test::load(1, 2));
  pub(hub, kChannelSurfaceRest, test::rest(1, 2, 0));
  pub(hub, kChannelSurfaceRest, test::rest(1, 1, 0));  // late, of load_seq 1
  const auto id = hub.add_client();
  const auto got = drain(hub, id);
  EXPECT_EQ(got, (V{"hello", "load", "rest:0"}));
}

TEST(Hub, OverflowingBrowserIsResynchronisedFromTheCache) {
  HubOptions o;
  o.max_reliable_bytes = 600;  // a few rest patches
  Hub hub(o);
  const auto id = hub.add_client();
  for (int seq = 1; seq <= 20; ++seq) {  // 20 surface changes the browser never reads
    pub(hub, kChannelLoad, test::load(1, seq, 2));
    pub(hub, kChannelSurfaceRest, test::rest(1, seq, 0));
    pub(hub, kChannelSurfaceRest, test::rest(1, seq, 1));
  }
  EXPECT_GT(hub.stats().resyncs, 0u);
  const auto got = drain(hub, id);
  ASSERT_GE(got.size(), 3u);
  // Whatever it missed, it ends with the current surface complete.
  EXPECT_EQ(V(got.end() - 3, got.end()), (V{"load", "rest:0", "rest:1"}));
  EXPECT_LT(got.size(), 12u) << "bounded, not 60 messages";
}

TEST(Hub, UndecodableIsCountedAndDropped) {
  Hub hub;
  const std::uint8_t junk[5] = {1, 2, 3, 4, 5};
  EXPECT_FALSE(hub.publish(kChannelDraw, junk, sizeof junk, 0, false));
  EXPECT_EQ(hub.stats().undecodable, 1u);
  EXPECT_EQ(hub.stats().received, 1u);
}

TEST(Hub, RemovedOrUnknownBrowserHasNothing) {
  Hub hub;
  const auto id = hub.add_client();
  hub.remove_client(id);
  EXPECT_EQ(hub.next(id), nullptr);
  EXPECT_FALSE(hub.has_pending(id));
  EXPECT_EQ(hub.stats().clients, 0u);
}

}  // namespace
}  // namespace tensorhap::viz
