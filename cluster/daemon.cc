#include "cluster/daemon.h"

#include <grpcpp/health_check_service_interface.h>
#include <pthread.h>
#include <signal.h>

#include "absl/strings/str_cat.h"
#include "cluster/channels.h"

namespace treeray {
namespace {

sigset_t TerminationSignals() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  return set;
}

}  // namespace

void BlockTerminationSignals() {
  const sigset_t set = TerminationSignals();
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
}

int WaitForTermination() {
  const sigset_t set = TerminationSignals();
  int sig = 0;
  while (sigwait(&set, &sig) != 0) {
  }
  return sig;
}

absl::StatusOr<ListeningServer> StartServer(const std::string& listen, grpc::Service* service,
                                            std::shared_ptr<grpc::ServerCredentials> credentials) {
  grpc::EnableDefaultHealthCheckService(true);
  ListeningServer out;
  grpc::ServerBuilder builder;
  builder.SetMaxReceiveMessageSize(kMaxMessageBytes);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_BDP_PROBE, 0);  // as ClusterChannelArgs says
  builder.AddListeningPort(listen, std::move(credentials), &out.port);
  builder.RegisterService(service);
  out.server = builder.BuildAndStart();
  if (!out.server || out.port == 0)
    return absl::UnavailableError(absl::StrCat("--listen ", listen, ": cannot listen there"));
  return out;
}

std::string WithPort(const std::string& listen, int port) {
  const size_t colon = listen.rfind(':');
  const std::string host = colon == std::string::npos ? listen : listen.substr(0, colon);
  return absl::StrCat(host, ":", port);
}

}  // namespace treeray
