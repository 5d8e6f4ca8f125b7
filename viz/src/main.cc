// tensorhap-viz: the browser visualizer's gateway. Serves the page (viz/web, bundled with three.js at build time)
// and a WebSocket on the same port, fed either by the four tensorhap LCM channels or by an LCM log file played at
// its recorded pace. docs/viz.md describes the page, the wire format and the tests.
//
//   tensorhap-viz [--lcm-url URL] [--port 8080] [--bind 127.0.0.1] [--www DIR]
//   tensorhap-viz --log FILE [--speed 1.0] [--loop] [--port ...]
//
// Threads: the main thread services HTTP/WebSocket (libwebsockets); one thread feeds the Hub from LCM or the log;
// one waits for SIGINT/SIGTERM. Exit codes: 0 stopped by a signal, 1 bad arguments, port, log file or LCM URL.
#include <fcntl.h>
#include <pthread.h>
#include <signal.h>
#include <time.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <optional>
#include <string>
#include <thread>

#include "server.h"
#include "tensorhap/viz/hub.h"
#include "tensorhap/viz/log_player.h"

#ifndef TENSORHAP_VIZ_WWW
#define TENSORHAP_VIZ_WWW "www"
#endif

using namespace tensorhap;

namespace {

std::int64_t wall_utime() {
  timespec ts;
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1000;
}

// LCM reports a bad URL on stderr itself, on its own line(s): catch that text so the error stays one line.
std::unique_ptr<lcm::LCM> open_lcm(const std::string& url) {
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC | O_NONBLOCK) != 0) return std::make_unique<lcm::LCM>(url);
  std::fflush(stderr);
  const int saved = ::dup(STDERR_FILENO);
  ::dup2(fds[1], STDERR_FILENO);
  auto lcm = std::make_unique<lcm::LCM>(url);
  std::fflush(stderr);
  ::dup2(saved, STDERR_FILENO);
  ::close(saved);
  ::close(fds[1]);
  std::string said;
  char buf[512];
  for (ssize_t n; (n = ::read(fds[0], buf, sizeof buf)) > 0;) said.append(buf, static_cast<std::size_t>(n));
  ::close(fds[0]);
  if (!lcm->good()) {
    for (char& c : said)
      if (c == '\n') c = ' ';
    while (!said.empty() && said.back() == ' ') said.pop_back();
    throw std::runtime_error("cannot open LCM" + (url.empty() ? std::string() : " URL " + url) +
                             (said.empty() ? std::string() : " (" + said + ")") +
                             "; for udpm, is there a multicast route? (docs/viz.md)");
  }
  if (!said.empty()) std::fprintf(stderr, "%s", said.c_str());  // a warning on success: pass it on
  return lcm;
}

// Raw LCM handler: the Hub decodes, so every channel shares one entry point.
struct LcmFeed {
  viz::Hub* hub;
  viz::Server* server;
  void handle(const lcm::ReceiveBuffer* rbuf, const std::string& channel) {
    hub->publish(channel, rbuf->data, rbuf->data_size, wall_utime(), false);
    server->wake();
  }
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"tensorhap-viz: the browser visualizer's gateway (LCM or an LCM log -> WebSocket + the page)"};
  std::string lcm_url;
  std::string log_path;
  double speed = 1.0;
  bool loop = false;
  viz::ServerOptions server_options;
  server_options.www = TENSORHAP_VIZ_WWW;
  std::string www = server_options.www.string();
  app.add_option("--lcm-url", lcm_url, "LCM provider URL (default: LCM's default, $LCM_DEFAULT_URL or udpm)");
  auto* log_opt = app.add_option("--log", log_path, "play this LCM log file instead of subscribing");
  app.add_option("--speed", speed, "log playback speed factor (with --log)")->needs(log_opt);
  app.add_flag("--loop", loop, "play the log again from the start when it ends (with --log)")->needs(log_opt);
  app.add_option("--port", server_options.port, "HTTP and WebSocket port")->capture_default_str();
  app.add_option("--bind", server_options.bind, "IPv4 address to listen on")->capture_default_str();
  app.add_option("--www", www, "directory with the page (index.html, viz.js, three/)")->capture_default_str();
  app.get_option("--lcm-url")->excludes(log_opt);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "tensorhap-viz: %s (see --help)\n", e.what());
    return 1;
  }
  server_options.www = www;

  // Signals are taken by one thread with sigwait, so the others never run a handler mid-call.
  sigset_t sigs;
  sigemptyset(&sigs);
  sigaddset(&sigs, SIGINT);
  sigaddset(&sigs, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &sigs, nullptr);
  ::signal(SIGPIPE, SIG_IGN);

  std::atomic<bool> stop{false};
  std::optional<viz::LogPlayer> player;
  std::unique_ptr<lcm::LCM> lcm;
  std::unique_ptr<viz::Hub> hub;
  std::unique_ptr<viz::Server> server;
  try {
    if (!log_path.empty()) {
      player.emplace(log_path, viz::LogPlayerOptions{speed, loop});
      hub = std::make_unique<viz::Hub>(viz::HubOptions{}, viz::encode_hello("log", log_path, speed, loop));
    } else {
      lcm = open_lcm(lcm_url);
      hub = std::make_unique<viz::Hub>(viz::HubOptions{},
                                       viz::encode_hello("lcm", lcm_url.empty() ? "default" : lcm_url, 1.0, false));
    }
    server = std::make_unique<viz::Server>(*hub, server_options);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "tensorhap-viz: %s\n", e.what());
    return 1;
  }

  LcmFeed feed{hub.get(), server.get()};
  std::thread source;
  if (player) {
    source = std::thread([&] {
      try {
        const std::uint64_t n = player->run(
            [&](std::string_view channel, const void* data, std::size_t size, std::int64_t) {
              hub->publish(channel, data, size, wall_utime(), true);
              server->wake();
            },
            stop);
        std::fprintf(stderr, "tensorhap-viz: log played: %llu events in %llu pass(es); still serving the last state\n",
                     static_cast<unsigned long long>(n), static_cast<unsigned long long>(player->passes()));
      } catch (const std::exception& e) {
        std::fprintf(stderr, "tensorhap-viz: %s\n", e.what());
      }
    });
  } else {
    for (const std::string_view ch :
         {viz::kChannelLoad, viz::kChannelSurfaceRest, viz::kChannelDraw, viz::kChannelSurface})
      lcm->subscribe(std::string(ch), &LcmFeed::handle, &feed);
    source = std::thread([&] {
      while (!stop.load())
        if (lcm->handleTimeout(100) < 0) {
          std::fprintf(stderr, "tensorhap-viz: LCM receive failed; no more messages\n");
          break;
        }
    });
  }

  std::thread signals([&] {
    int sig = 0;
    sigwait(&sigs, &sig);
    stop.store(true);
    server->wake();
  });

  std::fprintf(stderr, "tensorhap-viz: serving http://%s:%d/ (page from %s)\n", server_options.bind.c_str(),
               server_options.port, server_options.www.c_str());
  server->run(stop);
  // run() returns only on stop or a fatal service error; make sure every thread sees it.
  if (!stop.exchange(true)) pthread_kill(signals.native_handle(), SIGTERM);
  source.join();
  signals.join();

  const viz::HubStats s = hub->stats();
  std::fprintf(stderr,
               "tensorhap-viz: %llu messages received, %llu undecodable, %llu draws and %llu displacements "
               "coalesced for slow browsers, %llu resyncs\n",
               static_cast<unsigned long long>(s.received), static_cast<unsigned long long>(s.undecodable),
               static_cast<unsigned long long>(s.draws_coalesced), static_cast<unsigned long long>(s.disps_coalesced),
               static_cast<unsigned long long>(s.resyncs));
  return 0;
}
