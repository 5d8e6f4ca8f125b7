// The gateway's HTTP + WebSocket server (libwebsockets, one service thread): static files from the www directory
// and, on any path, WebSocket connections with subprotocol "tensorhap-viz" fed from the Hub. Each connection is
// written only when its socket is writable and takes one frame at a time from its outbox, so a slow browser holds
// nothing up: the Hub coalesces what it has not taken yet.
#pragma once

#include <libwebsockets.h>

#include <atomic>
#include <filesystem>
#include <string>
#include <vector>

#include "tensorhap/viz/hub.h"

namespace tensorhap::viz {

struct ServerOptions {
  std::string bind = "127.0.0.1";
  int port = 8080;
  std::filesystem::path www;
};

class Server {
 public:
  /// Checks the www directory (must hold index.html) and the address (binds a probe socket first so that a busy
  /// port reads "cannot listen on 127.0.0.1:8080: Address already in use"), then starts listening. Throws
  /// std::runtime_error with one line.
  Server(Hub& hub, ServerOptions options);
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  /// Thread-safe: the hub has something new; every connection is asked to write.
  void wake() noexcept;
  /// Services connections on the calling thread until `stop` is true (call wake() after setting it).
  void run(const std::atomic<bool>& stop);

  static int callback(lws* wsi, int reason, void* user, void* in, std::size_t len);

 private:
  Hub& hub_;
  ServerOptions options_;
  std::string www_;  // the mount keeps a pointer to it
  lws_http_mount mount_{};
  lws_context* context_ = nullptr;
  std::vector<unsigned char> scratch_;  // LWS_PRE + the frame being written
};

}  // namespace tensorhap::viz
