// Who hosts which slot: registration (a node's first call and its
// heartbeat), the spares that wait for a lost slot, and a lost slot's
// repair (a spare, or its own node back). Thread-safe.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "common/tree_slots.h"
#include "coordinator/coordinator_options.h"
#include "proto/cluster.grpc.pb.h"

namespace treeray {

struct Member {
  std::string address;  // empty: the slot has no node yet
  // Shared: a frame keeps the stubs it started with while a node
  // registers anew.
  std::shared_ptr<wire::NodeService::Stub> stub;
  uint64_t placed_version = 0;  // scene version it holds
  uint64_t memory_bytes = 0;
  absl::Time last_seen;  // its last registration (heartbeat)
};

class Membership {
 public:
  explicit Membership(const CoordinatorOptions& options);

  // A node at `address` joins as slot `wanted` (Coordinator::Register).
  absl::StatusOr<Slot> Register(const std::string& address, Slot wanted, uint64_t memory_bytes);
  // The slots' members as they are now, index = slot - 1.
  std::vector<Member> Members() const;
  // The spares heard from within the heartbeat timeout, in the order they came.
  std::vector<std::string> LiveSpares() const;
  // UNAVAILABLE naming the slots no node has registered for.
  absl::Status CheckRegistered() const;
  // The members whose stub is still `stubs[k - 1]` now hold scene `version`.
  void MarkPlaced(const std::vector<std::shared_ptr<wire::NodeService::Stub>>& stubs,
                  uint64_t version);

  std::string Where(Slot k) const;  // "slot 3 (10.0.0.4:7000)"
  // What a node's failed `step` means here, naming the slot and keeping
  // the node's status code.
  absl::Status NodeError(Slot k, const std::string& step, const grpc::Status& st) const;

  // After a failed try: the slots whose node is gone (unreachable, or
  // back but empty), each with the address it had. None = the failure was
  // not a lost node.
  std::vector<std::pair<Slot, std::string>> LostSlots() const;
  // Gives lost slot `k` a node (a spare, or its own returned) within
  // `wait`, and says which; fails naming the slot.
  absl::StatusOr<std::string> ReplaceNode(Slot k, const std::string& lost_address,
                                          absl::Duration wait);

 private:
  // Spares not heard from within the heartbeat timeout are gone (with
  // their channels).
  void DropQuietSpares(absl::Time now) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const CoordinatorOptions& options_;
  mutable absl::Mutex mu_;
  std::vector<Member> members_ ABSL_GUARDED_BY(mu_);  // index = slot - 1
  std::vector<Member> spares_ ABSL_GUARDED_BY(mu_);   // in the order they came
};

}  // namespace treeray
