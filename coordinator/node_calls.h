// How the coordinator calls its nodes: contexts with deadlines, one unary
// call to many slots at once, and what a node's failed step means to the
// caller.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/time/time.h"
#include "common/tree_slots.h"

namespace treeray {

using Clock = std::chrono::steady_clock;
inline double SecondsSince(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

std::unique_ptr<grpc::ClientContext> CallContext(absl::Duration deadline);
std::vector<std::unique_ptr<grpc::ClientContext>> CallContexts(size_t count,
                                                               absl::Duration deadline);

// A random nonzero key (the cluster's, a placement's edit key).
uint64_t RandomKey();

// What a node's failed `step` means to the coordinator's caller: the
// node's own code travels on (its INVALID_ARGUMENT is the caller's bad
// input, exit 2 at the CLI), named by `where` ("slot 3 (host:port)"); a
// transport failure (UNAVAILABLE, DEADLINE_EXCEEDED) says it is unreachable.
absl::Status NodeStepError(const std::string& where, const std::string& step,
                           const grpc::Status& st);

// One unary RPC to many slots at once and a wait for every answer: a
// frame's start and each poll cost one round trip, not one per slot.
// `start(k, ctx, cq)` begins slot k's call on `cq` (a stub's Async*).
// The answers are taken from a completion queue on this thread, so every
// reply is parsed here: nothing of ours runs on gRPC's threads (and
// ThreadSanitizer has no handoff to miss).
template <typename Reply, typename Start>
std::vector<grpc::Status> CallEach(const std::vector<Slot>& slots,
                                   std::vector<std::unique_ptr<grpc::ClientContext>> ctxs,
                                   std::vector<Reply>& replies, Start start) {
  const size_t m = slots.size();
  std::vector<grpc::Status> status(m);
  replies.assign(m, Reply());
  grpc::CompletionQueue cq;
  std::vector<std::unique_ptr<grpc::ClientAsyncResponseReader<Reply>>> calls(m);
  for (size_t i = 0; i < m; ++i) {
    calls[i] = start(slots[i], ctxs[i].get(), &cq);
    calls[i]->Finish(&replies[i], &status[i], reinterpret_cast<void*>(i));
  }
  void* tag = nullptr;
  bool ok = false;
  // Every call ends (each has a deadline in its context), so this takes m tags.
  for (size_t done = 0; done < m && cq.Next(&tag, &ok); ++done) {
  }
  cq.Shutdown();
  while (cq.Next(&tag, &ok)) {
  }
  return status;
}

}  // namespace treeray
