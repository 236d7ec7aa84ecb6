// The CoordinatorService over a Coordinator: registration, scene upload
// (into a private folder, then loaded and validated), render with a stream
// of progress and tiles, edits, status and inspection. It checks each
// caller and converts statuses at this edge; the coordinator does the work.
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <cstdint>
#include <string>

#include "coordinator/coordinator.h"
#include "proto/cluster.grpc.pb.h"

namespace treeray {

struct ServiceOptions {
  // When set, every call but the health service's must carry it
  // ("authorization: Bearer TOKEN"); a node may show its certificate instead.
  std::string token;
  bool tls = false;  // the port is TLS: Register then asks for a node's certificate
  uint64_t max_upload_bytes = uint64_t{8} << 30;  // a scene upload's files together
  int max_renders = 4;                            // running or waiting at once
};

class CoordinatorServiceImpl final : public wire::CoordinatorService::Service {
 public:
  explicit CoordinatorServiceImpl(Coordinator* coordinator, ServiceOptions options = {})
      : coordinator_(coordinator), options_(std::move(options)) {}
  grpc::Status Register(grpc::ServerContext*, const wire::RegisterRequest* request,
                        wire::RegisterReply* reply) override;
  grpc::Status UploadScene(grpc::ServerContext*, grpc::ServerReader<wire::FileChunk>* reader,
                           wire::SceneInfo* info) override;
  grpc::Status Render(grpc::ServerContext*, const wire::RenderRequest* request,
                      grpc::ServerWriter<wire::RenderUpdate>* writer) override;
  grpc::Status Status(grpc::ServerContext*, const wire::Empty*,
                      wire::ClusterStatus* status) override;
  grpc::Status EditScene(grpc::ServerContext*, grpc::ServerReader<wire::FileChunk>* reader,
                         wire::EditSummary* summary) override;
  grpc::Status InspectTree(grpc::ServerContext*, const wire::Empty*,
                           wire::TreeInspection* out) override;

 private:
  // OK when the caller may make call `what`: it sent the token, or (for a
  // node's Register, `node_call`) showed a certificate from the CA.
  grpc::Status Authorize(grpc::ServerContext* ctx, const char* what, bool node_call) const;
  Coordinator* coordinator_;
  const ServiceOptions options_;
  std::atomic<int> renders_{0};  // running or waiting
};

}  // namespace treeray
