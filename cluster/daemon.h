// What both daemons (treeray-node, treeray-coordinator) do alike: stop on
// SIGTERM/SIGINT, serve the standard gRPC health service, and say where
// they listen.
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

#include "absl/status/statusor.h"

namespace treeray {

// Call first in main, before any thread starts, so that every thread
// inherits the blocked signals and only WaitForTermination sees them.
void BlockTerminationSignals();
// Returns the signal that asked the process to stop.
int WaitForTermination();

struct ListeningServer {
  std::unique_ptr<grpc::Server> server;
  int port = 0;  // the bound port (the one asked for, or the kernel's for :0)
};
// Builds and starts a server on `listen` (HOST:PORT) with `service` and the
// health service, secured by `credentials`.
absl::StatusOr<ListeningServer> StartServer(const std::string& listen, grpc::Service* service,
                                            std::shared_ptr<grpc::ServerCredentials> credentials);

// HOST:PORT with the port replaced by `port` when it was 0.
std::string WithPort(const std::string& listen, int port);

}  // namespace treeray
