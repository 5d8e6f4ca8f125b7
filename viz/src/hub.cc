#include "tensorhap/viz/hub.h"

#include <string_view>
#include <utility>

namespace tensorhap::viz {

Hub::Hub(HubOptions options, WireMessage hello)
    : options_(options), hello_(std::make_shared<const WireMessage>(std::move(hello))) {}

bool Hub::publish(std::string_view channel, const void* data, std::size_t size, std::int64_t gateway_utime,
                  bool replay) {
  // Decode and encode outside the lock: the LCM thread must not hold up the browsers' writers for that long.
  std::optional<WireMessage> w = encode_lcm(channel, data, size, gateway_utime, replay);
  std::lock_guard lock(mu_);
  ++stats_.received;
  if (!w) {
    ++stats_.undecodable;
    return false;
  }
  publish_locked(std::make_shared<const WireMessage>(std::move(*w)));
  return true;
}

void Hub::publish(MessagePtr message) {
  std::lock_guard lock(mu_);
  ++stats_.received;
  publish_locked(message);
}

void Hub::publish_locked(const MessagePtr& m) {
  using Kind = WireMessage::Kind;
  switch (m->kind) {
    case Kind::kHello:
      return;
    case Kind::kLoad: {
      const Key k = key_of(*m);
      const bool same = key_ && *key_ == k;
      load_ = m;
      if (same) return;  // the periodic repeat: browsers already have it (load_seq changes with any change)
      key_ = k;
      std::erase_if(rest_, [&](const auto& e) { return !(key_of(*e.second) == k); });
      std::erase_if(disp_, [&](const auto& e) { return !(key_of(*e.second) == k); });
      for (auto& [id, box] : clients_) {
        box.disps.clear();                     // of the old surface
        if (!push_reliable(box, m)) continue;  // resynchronised: the snapshot already holds the patches
        bool whole = true;
        for (const auto& [p, r] : rest_)
          if (whole) whole = push_reliable(box, r);
        if (!whole) continue;
        for (const auto& [p, d] : disp_) box.disps[p] = d;
      }
      return;
    }
    case Kind::kRest: {
      auto it = rest_.find(m->patch);
      const bool current = key_ && *key_ == key_of(*m);
      // A straggler of another load must not evict the current load's patch from the cache.
      if (!current && it != rest_.end() && key_ && key_of(*it->second) == *key_) return;
      // A repeat of a patch every browser already has is not sent again (the bridge repeats them with each load).
      // Same load, same vertices, positions and triangles; only the header's utime differs.
      const bool repeat = it != rest_.end() && key_of(*it->second) == key_of(*m) &&
                          std::string_view(it->second->bytes).substr(it->second->arrays_offset) ==
                              std::string_view(m->bytes).substr(m->arrays_offset);
      rest_[m->patch] = m;
      if (repeat || !current) return;
      for (auto& [id, box] : clients_) push_reliable(box, m);
      return;
    }
    case Kind::kDisp: {
      auto it = disp_.find(m->patch);
      const bool current = key_ && *key_ == key_of(*m);
      if (!current && it != disp_.end() && key_ && key_of(*it->second) == *key_) return;
      disp_[m->patch] = m;
      if (!current) return;
      for (auto& [id, box] : clients_) {
        MessagePtr& slot = box.disps[m->patch];
        if (slot) ++stats_.disps_coalesced;
        slot = m;
      }
      return;
    }
    case Kind::kDraw:
      draw_ = m;
      for (auto& [id, box] : clients_) {
        if (box.draw) ++stats_.draws_coalesced;
        box.draw = m;
      }
      return;
  }
}

bool Hub::push_reliable(Outbox& box, const MessagePtr& m) {
  if (box.reliable_bytes + m->bytes.size() > options_.max_reliable_bytes) {
    // A browser this far behind cannot catch up message by message: start it over from the cache, which already
    // holds `m`.
    ++stats_.resyncs;
    box = Outbox{};
    fill_snapshot(box);
    return false;
  }
  box.reliable_bytes += m->bytes.size();
  box.reliable.push_back(m);
  return true;
}

void Hub::fill_snapshot(Outbox& box) const {
  const auto add = [&](const MessagePtr& m) {
    box.reliable_bytes += m->bytes.size();
    box.reliable.push_back(m);
  };
  add(hello_);
  if (load_) {
    add(load_);
    for (const auto& [p, r] : rest_)
      if (key_of(*r) == *key_) add(r);
    for (const auto& [p, d] : disp_)
      if (key_of(*d) == *key_) box.disps[p] = d;
  }
  box.draw = draw_;
}

Hub::ClientId Hub::add_client() {
  std::lock_guard lock(mu_);
  const ClientId id = next_id_++;
  fill_snapshot(clients_[id]);
  return id;
}

void Hub::remove_client(ClientId id) {
  std::lock_guard lock(mu_);
  clients_.erase(id);
}

MessagePtr Hub::next(ClientId id) {
  std::lock_guard lock(mu_);
  auto it = clients_.find(id);
  if (it == clients_.end()) return nullptr;
  Outbox& box = it->second;
  if (!box.reliable.empty()) {
    MessagePtr m = std::move(box.reliable.front());
    box.reliable.pop_front();
    box.reliable_bytes -= m->bytes.size();
    return m;
  }
  if (!box.disps.empty()) {
    MessagePtr m = std::move(box.disps.begin()->second);
    box.disps.erase(box.disps.begin());
    return m;
  }
  return std::exchange(box.draw, nullptr);
}

bool Hub::has_pending(ClientId id) const {
  std::lock_guard lock(mu_);
  auto it = clients_.find(id);
  if (it == clients_.end()) return false;
  return !it->second.reliable.empty() || !it->second.disps.empty() || it->second.draw != nullptr;
}

HubStats Hub::stats() const {
  std::lock_guard lock(mu_);
  HubStats s = stats_;
  s.clients = clients_.size();
  return s;
}

}  // namespace tensorhap::viz
