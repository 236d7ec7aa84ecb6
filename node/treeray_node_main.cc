// treeray-node: one slot of the tree of processors, as a daemon.
//   treeray-node --listen HOST:PORT --coordinator HOST:PORT [--slot K]
#include <malloc.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <csignal>
#include <cstdio>
#include <string>
#include <thread>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "cluster/daemon.h"
#include "cluster/grpc_status.h"
#include "cluster/transport_flags.h"
#include "common/byte_count.h"
#include "common/flag_names.h"
#include "common/http_server.h"
#include "common/log_line.h"
#include "common/metrics_text.h"
#include "node/node_service.h"

ABSL_FLAG(std::string, listen, "0.0.0.0:7000",
          "HOST:PORT to serve the node service on (port 0 = any free one)");
ABSL_FLAG(std::string, coordinator, "",
          "HOST:PORT of the treeray-coordinator to register with (required)");
ABSL_FLAG(uint32_t, slot, 0, "tree slot to host (1..N); 0 = the coordinator assigns one");
ABSL_FLAG(bool, slot_from_ordinal, false,
          "take the slot from this host's name, NAME-K -> slot K + 1 (a Kubernetes StatefulSet "
          "pod's ordinal)");
ABSL_FLAG(std::string, advertise, "",
          "HOST:PORT the coordinator and peers reach this node at; default: --listen's host (this "
          "host's name "
          "when it is 0.0.0.0) with the bound port");
ABSL_FLAG(int, threads, 0, "tracing workers (0 = all cores)");
ABSL_FLAG(std::string, log_format, "text",
          "stderr lines: text (\"program: message\") or json (one object per line)");
ABSL_FLAG(std::string, metrics, "",
          "HOST:PORT to serve /metrics on over HTTP (Prometheus text format; port 0 = any free "
          "one; PORT or :PORT = "
          "127.0.0.1 only); with --token-file a scraper must send the token (Authorization: "
          "Bearer); off when empty");
ABSL_FLAG(std::string, memory, "",
          "BYTES this node may spend on its slot over the daemon's start-up footprint: share, "
          "placement window and frame buffers (suffix K, M, G or T for powers of 1024); a share "
          "that needs more fails placement naming the slot; default: the machine's physical "
          "memory");

namespace treeray {
namespace {

std::string AdvertisedAddress(const std::string& listen, int port) {
  if (!absl::GetFlag(FLAGS_advertise).empty()) return absl::GetFlag(FLAGS_advertise);
  std::string addr = WithPort(listen, port);
  const std::string host = addr.substr(0, addr.rfind(':'));
  if (host == "0.0.0.0" || host == "[::]" || host.empty()) {
    char name[256] = {0};
    gethostname(name, sizeof(name) - 1);
    addr = std::string(name) + ":" + std::to_string(port);
  }
  return addr;
}

// The slot --slot names, or (--slot_from_ordinal) the one after a
// StatefulSet pod's ordinal: "treeray-node-3" hosts slot 4.
absl::StatusOr<uint32_t> SlotFromFlags() {
  uint32_t slot = absl::GetFlag(FLAGS_slot);
  if (!absl::GetFlag(FLAGS_slot_from_ordinal)) return slot;
  char name[256] = {0};
  gethostname(name, sizeof(name) - 1);
  const std::string host(name);
  const size_t dash = host.rfind('-');
  uint32_t ordinal = 0;
  if (dash == std::string::npos || !absl::SimpleAtoi(host.substr(dash + 1), &ordinal))
    return absl::InvalidArgumentError(
        absl::StrCat("--slot_from_ordinal: host name '", host, "' does not end in -ORDINAL"));
  return ordinal + 1;
}

// --threads and --memory.
absl::StatusOr<NodeOptions> OptionsFromFlags() {
  if (absl::GetFlag(FLAGS_threads) < 0)
    return absl::InvalidArgumentError("--threads: must be >= 0");
  NodeOptions options;
  options.threads = absl::GetFlag(FLAGS_threads);
  if (!absl::GetFlag(FLAGS_memory).empty()) {
    auto bytes = ParseByteCount(absl::GetFlag(FLAGS_memory));
    if (!bytes.ok())
      return absl::InvalidArgumentError(absl::StrCat("--memory: ", bytes.status().message()));
    options.memory_bytes = *bytes;
  }
  return options;
}

// Registers with the coordinator, then keeps registering as a heartbeat
// until `stop`: a coordinator that restarted learns the node again. A
// refusal (bad slot, no room, no credentials) ends the daemon with exit
// code 2 (set in `exit_code`, then SIGTERM to this process).
void RegisterUntilStopped(NodeServiceImpl& host, const Transport& transport,
                          const std::string& token, const std::string& coordinator,
                          const std::string& address, const std::string& listening, uint32_t slot,
                          uint64_t memory, absl::Notification& stop, std::atomic<int>& exit_code) {
  auto stub = wire::CoordinatorService::NewStub(transport.Channels(token)(coordinator));
  bool ready = false;
  int64_t said_slot = -1;  // the slot last logged (0 = spare)
  std::string last_error;
  do {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
    wire::RegisterRequest req;
    req.set_address(address);
    req.set_slot(slot);
    req.set_memory_bytes(memory);
    wire::RegisterReply reply;
    const grpc::Status st = stub->Register(&ctx, req, &reply);
    if (st.ok()) {
      host.TrustCoordinator(reply.cluster_key());
      ready = true;
      // A spare waits, heartbeating, until a frame that lost a node
      // gives it the slot (it learns which from its configuration).
      if (reply.slot() != said_slot && reply.slot() == 0)
        LogF("treeray-node",
             "spare ready at %s (all %u slots are taken; listening on %s, coordinator %s)\n",
             address.c_str(), reply.slot_count(), listening.c_str(), coordinator.c_str());
      else if (reply.slot() != said_slot)
        LogF("treeray-node", "slot %u of %u ready at %s (listening on %s, coordinator %s)\n",
             reply.slot(), reply.slot_count(), address.c_str(), listening.c_str(),
             coordinator.c_str());
      said_slot = reply.slot();
      last_error.clear();
    } else {
      if (st.error_code() == grpc::StatusCode::INVALID_ARGUMENT ||
          st.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED ||
          st.error_code() == grpc::StatusCode::UNAUTHENTICATED) {
        LogF("treeray-node", "error: coordinator %s refused: %s\n", coordinator.c_str(),
             st.error_message().c_str());
        exit_code = 2;
        kill(getpid(), SIGTERM);
        return;
      }
      if (st.error_message() != last_error)
        LogF("treeray-node", "coordinator %s not reachable %s(%s%s); retrying\n",
             coordinator.c_str(), ready ? "" : "yet ", st.error_message().c_str(),
             transport.Hint(st).c_str());
      last_error = st.error_message();
    }
  } while (!stop.WaitForNotificationWithTimeout(ready ? absl::Seconds(5) : absl::Seconds(1)));
}

int Main() {
  auto fail = [](const absl::Status& st, int code) {
    LogF("treeray-node", "error: %s\n", std::string(st.message()).c_str());
    return code;
  };
  if (absl::Status st = SetLogFormat(absl::GetFlag(FLAGS_log_format)); !st.ok()) {
    std::fprintf(stderr, "%s: error: %s\n", "treeray-node", std::string(st.message()).c_str());
    return 2;
  }
  const std::string coordinator = absl::GetFlag(FLAGS_coordinator);
  if (coordinator.empty())
    return fail(absl::InvalidArgumentError("--coordinator HOST:PORT is required"), 2);
  auto slot = SlotFromFlags();
  if (!slot.ok()) return fail(slot.status(), 2);
  auto options = OptionsFromFlags();
  if (!options.ok()) return fail(options.status(), 2);
  const uint64_t memory = options->memory_bytes > 0 ? options->memory_bytes : PhysicalMemoryBytes();
  auto transport = TransportFromFlags(/*daemon=*/true);
  if (!transport.ok()) return fail(transport.status(), 2);
  auto token = TokenFromFlags();
  if (!token.ok()) return fail(token.status(), 2);
  // Every call to a peer carries the token; every call here must.
  options->token = *token;
  options->channels = transport->Channels(*token);
  options->log = true;
  NodeServiceImpl host(*options);
  const std::string listen = absl::GetFlag(FLAGS_listen);
  // Only daemons of the cluster talk to a node: with TLS they show a
  // certificate from the cluster's CA.
  auto server = StartServer(listen, &host, transport->ServerCredentials(ClientCerts::kRequire));
  if (!server.ok()) return fail(server.status(), 1);
  const std::string address = AdvertisedAddress(listen, server->port);
  std::unique_ptr<HttpServer> metrics;
  if (const std::string at = absl::GetFlag(FLAGS_metrics); !at.empty()) {
    auto started = HttpServer::Start(
        at,
        {{"/metrics",
          [&host](const std::string&) {
            return HttpResponse{200, MetricsText::kContentType, host.MetricsText()};
          }}},
        *token);
    if (!started.ok())
      return fail(absl::Status(started.status().code(),
                               absl::StrCat("--metrics: ", started.status().message())),
                  1);
    metrics = *std::move(started);
    LogF("treeray-node", "metrics at http://%s/metrics\n", metrics->address().c_str());
  }
  absl::Notification stop;
  // Set by the registrar, read here after the signal it sends (a handoff
  // through the kernel that no sanitizer sees).
  std::atomic<int> exit_code{0};
  std::thread registrar([&] {
    RegisterUntilStopped(host, *transport, *token, coordinator, address,
                         WithPort(listen, server->port), *slot, memory, stop, exit_code);
  });
  const int sig = WaitForTermination();
  if (exit_code.load() == 0) LogF("treeray-node", "signal %d, stopping\n", sig);
  stop.Notify();
  registrar.join();
  metrics.reset();
  server->server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
  host.Stop();
  return exit_code.load();
}

}  // namespace
}  // namespace treeray

int main(int argc, char** argv) {
  treeray::BlockTerminationSignals();
  // A node keeps a --memory cap: glibc's default of eight arenas per core
  // keeps what each thread freed for that thread, so a node placed again
  // held its last tree's pages in arenas the next one did not use (3 MB
  // more per slot of a 300k-triangle share, 8 at the root). One arena per
  // core still lets every worker allocate beside another.
  mallopt(M_ARENA_MAX, static_cast<int>(std::max(1u, std::thread::hardware_concurrency())));
  absl::SetProgramUsageMessage(
      "treeray-node --listen HOST:PORT --coordinator HOST:PORT [--slot K] [--advertise HOST:PORT]");
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
  std::vector<std::string> flag_names;
  treeray::AcceptDashedFlagNames(argc, argv, flag_names);
  absl::ParseCommandLine(argc, argv);
  return treeray::Main();
}
