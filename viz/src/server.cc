#include "server.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <stdexcept>

namespace tensorhap::viz {
namespace {

struct Session {
  Hub::ClientId id;
};

const lws_protocols* protocols() {
  static const lws_protocols list[] = {
      {"http", lws_callback_http_dummy, 0, 0, 0, nullptr, 0},
      {"tensorhap-viz",
       [](lws* wsi, lws_callback_reasons reason, void* user, void* in, std::size_t len) {
         return Server::callback(wsi, static_cast<int>(reason), user, in, len);
       },
       sizeof(Session), 4096, 0, nullptr, 0},
      {nullptr, nullptr, 0, 0, 0, nullptr, 0},
  };
  return list;
}

// libwebsockets logs with its own timestamps and levels; keep only errors, on one line each, named.
void lws_log(int /*level*/, const char* line) { std::fprintf(stderr, "tensorhap-viz: lws: %s", line); }

void probe_listen(const std::string& bind, int port) {
  in_addr addr{};
  if (inet_pton(AF_INET, bind.c_str(), &addr) != 1)
    throw std::runtime_error("--bind " + bind + ": not an IPv4 address");
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) throw std::runtime_error(std::string("socket: ") + std::strerror(errno));
  const int one = 1;
  ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);  // as libwebsockets does: TIME_WAIT is no conflict
  sockaddr_in sa{};
  sa.sin_family = AF_INET;
  sa.sin_port = htons(static_cast<std::uint16_t>(port));
  sa.sin_addr = addr;
  const int rc = ::bind(fd, reinterpret_cast<const sockaddr*>(&sa), sizeof sa);
  const int err = errno;
  ::close(fd);
  if (rc != 0)
    throw std::runtime_error("cannot listen on " + bind + ":" + std::to_string(port) + ": " + std::strerror(err));
}

}  // namespace

Server::Server(Hub& hub, ServerOptions options) : hub_(hub), options_(std::move(options)) {
  if (options_.port < 1 || options_.port > 65535)
    throw std::runtime_error("--port " + std::to_string(options_.port) + ": not in 1..65535");
  std::error_code ec;
  if (!std::filesystem::is_regular_file(options_.www / "index.html", ec))
    throw std::runtime_error("--www " + options_.www.string() +
                             ": no index.html there (build the tensorhap_viz_www target, or pass --www DIR)");
  probe_listen(options_.bind, options_.port);
  www_ = std::filesystem::absolute(options_.www).lexically_normal().string();

  lws_set_log_level(LLL_ERR, lws_log);
  mount_.mountpoint = "/";
  mount_.mountpoint_len = 1;
  mount_.origin = www_.c_str();
  mount_.def = "index.html";
  mount_.origin_protocol = LWSMPRO_FILE;
  // The page is rebuilt in place during development: let the browser revalidate rather than use a stale module.
  mount_.cache_max_age = 0;
  mount_.cache_revalidate = 1;

  lws_context_creation_info info{};
  info.port = options_.port;
  info.iface = options_.bind.c_str();
  info.protocols = protocols();
  info.mounts = &mount_;
  info.gid = -1;
  info.uid = -1;
  info.user = this;
  info.options = LWS_SERVER_OPTION_DISABLE_IPV6 | LWS_SERVER_OPTION_VALIDATE_UTF8;
  context_ = lws_create_context(&info);
  if (context_ == nullptr)
    throw std::runtime_error("cannot listen on " + options_.bind + ":" + std::to_string(options_.port) +
                             " (libwebsockets could not create its context)");
}

Server::~Server() {
  if (context_ != nullptr) lws_context_destroy(context_);
}

void Server::wake() noexcept {
  if (context_ != nullptr) lws_cancel_service(context_);
}

void Server::run(const std::atomic<bool>& stop) {
  while (!stop.load()) {
    if (lws_service(context_, 0) < 0) break;
  }
}

int Server::callback(lws* wsi, int reason, void* user, void* /*in*/, std::size_t /*len*/) {
  auto* self = static_cast<Server*>(lws_context_user(lws_get_context(wsi)));
  auto* session = static_cast<Session*>(user);
  switch (reason) {
    case LWS_CALLBACK_ESTABLISHED:
      session->id = self->hub_.add_client();
      lws_callback_on_writable(wsi);
      return 0;
    case LWS_CALLBACK_CLOSED:
      self->hub_.remove_client(session->id);
      return 0;
    case LWS_CALLBACK_EVENT_WAIT_CANCELLED:
      // Sent once per protocol: ask every connection of ours to write; one with an empty outbox writes nothing.
      lws_callback_on_writable_all_protocol(lws_get_context(wsi), &protocols()[1]);
      return 0;
    case LWS_CALLBACK_SERVER_WRITEABLE: {
      const MessagePtr m = self->hub_.next(session->id);
      if (!m) return 0;
      self->scratch_.resize(LWS_PRE + m->bytes.size());
      std::memcpy(self->scratch_.data() + LWS_PRE, m->bytes.data(), m->bytes.size());
      const int n = lws_write(wsi, self->scratch_.data() + LWS_PRE, m->bytes.size(),
                              m->binary ? LWS_WRITE_BINARY : LWS_WRITE_TEXT);
      if (n < 0) return -1;  // closes this connection only
      if (self->hub_.has_pending(session->id)) lws_callback_on_writable(wsi);
      return 0;
    }
    case LWS_CALLBACK_RECEIVE:
      return 0;  // the page sends nothing the gateway needs
    default:
      return 0;
  }
}

}  // namespace tensorhap::viz
