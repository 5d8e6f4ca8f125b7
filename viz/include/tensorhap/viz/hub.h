// The gateway's state between LCM and the browsers: the cache that lets a late browser see the whole picture at
// once, and one bounded outbox per browser so that a slow one never holds anything up (it only sees fewer frames).
//
// Cache, keyed by the current load (generation, load_seq): the latest load, the rest patch and the latest
// displacement of every patch. A load with a new key drops the patches of other keys; patches that arrive before
// their load are kept (and sent when the load comes) because a gateway may start between a load and its patches.
//
// Per-browser outbox, in sending order:
//   1. reliable: hello, load and rest patches, in arrival order (bounded in bytes: on overflow the outbox is
//      emptied and refilled with a fresh snapshot, so the browser resynchronises instead of growing a backlog);
//   2. displacements: at most one per patch, the newest replaces an unsent older one (each is absolute);
//   3. draw: at most one, the newest replaces an unsent older one.
// Thread-safe (one mutex, held only for queue operations: encoding happens before it is taken). Not real-time.
#pragma once

#include <cstdint>
#include <deque>
#include <map>
#include <mutex>
#include <optional>
#include <string>

#include "tensorhap/viz/encode.h"

namespace tensorhap::viz {

struct HubOptions {
  std::size_t max_reliable_bytes = 8u << 20;  ///< per browser; past it the outbox resyncs from the cache
};

struct HubStats {
  std::uint64_t received = 0;         ///< messages given to publish()
  std::uint64_t undecodable = 0;      ///< of which did not decode (or were of another channel)
  std::uint64_t draws_coalesced = 0;  ///< draws replaced before a browser took them (all browsers)
  std::uint64_t disps_coalesced = 0;  ///< displacements replaced before a browser took them
  std::uint64_t resyncs = 0;          ///< outboxes that overflowed and were refilled from the cache
  std::size_t clients = 0;
};

class Hub {
 public:
  using ClientId = std::uint64_t;

  explicit Hub(HubOptions options = {}, WireMessage hello = encode_hello("none", "", 1.0, false));

  /// Decodes one LCM message, updates the cache and queues it for every browser. Returns false (and counts it)
  /// when it does not decode. `gateway_utime`: wall clock at reception, µs; `replay`: it comes from a log file.
  bool publish(std::string_view channel, const void* data, std::size_t size, std::int64_t gateway_utime, bool replay);
  /// Same, for a message that is already encoded (tests; the log player and LCM go through publish()).
  void publish(MessagePtr message);

  /// A new browser: its outbox starts with hello and the snapshot (load, every rest, every displacement, draw).
  ClientId add_client();
  void remove_client(ClientId id);
  /// The next frame for `id`, or nullptr when its outbox is empty (or it is unknown).
  MessagePtr next(ClientId id);
  bool has_pending(ClientId id) const;

  HubStats stats() const;

 private:
  struct Key {
    std::string generation;
    std::int32_t load_seq = 0;
    bool operator==(const Key&) const = default;
  };
  struct Outbox {
    std::deque<MessagePtr> reliable;
    std::size_t reliable_bytes = 0;
    std::map<std::int32_t, MessagePtr> disps;
    MessagePtr draw;
  };

  static Key key_of(const WireMessage& m) { return {m.generation, m.load_seq}; }
  void fill_snapshot(Outbox& box) const;  // with mu_ held
  // Appends, or (past the bound) refills the outbox from the cache and returns false.
  bool push_reliable(Outbox& box, const MessagePtr& m);
  void publish_locked(const MessagePtr& m);

  HubOptions options_;
  MessagePtr hello_;
  mutable std::mutex mu_;
  MessagePtr load_;
  std::optional<Key> key_;  // the current load's
  std::map<std::int32_t, MessagePtr> rest_;
  std::map<std::int32_t, MessagePtr> disp_;
  MessagePtr draw_;
  std::map<ClientId, Outbox> clients_;
  ClientId next_id_ = 1;
  HubStats stats_;
};

}  // namespace tensorhap::viz
