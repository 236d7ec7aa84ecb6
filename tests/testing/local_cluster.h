// A real cluster for multi-process tests: a treeray-coordinator and N
// treeray-node daemons on 127.0.0.1 with kernel-chosen ports, each daemon's
// log in a scratch file; stopped with SIGTERM (then SIGKILL) on
// destruction. Every wait is bounded.
#pragma once

#include <sys/types.h>

#include <map>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "tests/testing/test_support.h"

namespace treeray::testing {

class LocalCluster {
 public:
  LocalCluster() = default;
  ~LocalCluster();
  LocalCluster(const LocalCluster&) = delete;
  LocalCluster& operator=(const LocalCluster&) = delete;

  // Starts the coordinator and `nodes` nodes (node k asks for slot k) and
  // waits until each has logged that it is ready.
  absl::Status Start(int nodes, int threads_per_node);
  // More flags for slot `slot`'s node from its next start (Start, Restart).
  void SetNodeArgs(int slot, std::vector<std::string> args) { node_args_[slot] = std::move(args); }
  // More flags for the coordinator (before Start).
  void SetCoordinatorArgs(std::vector<std::string> args) { coordinator_args_ = std::move(args); }
  // One more node, started without --slot: a spare while every slot is
  // taken. Returns its number (after the N slots' nodes: N + 1, ...), which
  // Kill, Restart and Log take like a slot's.
  absl::StatusOr<int> AddSpare();
  int daemon_count() const { return static_cast<int>(nodes_.size()); }
  const std::string& coordinator() const { return coordinator_; }
  const std::string& node_address(int slot) const { return nodes_[slot - 1].address; }
  // Nodes are numbered as started: node k (k <= N) asked for slot k; the
  // rest are spares. After a frame gave a spare a slot, SlotOf says which.
  // SIGKILL: the node is gone without a word.
  void Kill(int slot);
  // SIGSTOP / SIGCONT: the node stalls (reads nothing, answers nothing)
  // and then goes on where it was.
  void Pause(int slot);
  void Resume(int slot);
  // A fresh node for `slot` (after Kill), on a new port, with the flags it
  // had (a spare's none).
  absl::Status Restart(int slot);
  // SIGKILLs the coordinator and starts a fresh one on the same address
  // with the same flags (the nodes find it again by themselves).
  absl::Status RestartCoordinator();
  // The slot node `node` last said it is ready for (0 = a spare, -1 = none).
  int SlotOf(int node) const;
  bool Running(int node) const { return nodes_[node - 1].pid > 0; }
  // The node's process id (for its memory), -1 when not running.
  int Pid(int node) const { return nodes_[node - 1].pid; }
  int CoordinatorPid() const { return coord_.pid; }
  // SIGTERM to everything; true when each daemon still running exited 0
  // within `seconds`.
  bool Stop(double seconds = 10);
  std::string Log(int slot) const;  // 0 = the coordinator's

 private:
  struct Daemon {
    pid_t pid = -1;
    std::string log;
    std::string address;
    int slot = 0;  // what it asked for; 0 = none (a spare)
  };
  absl::StatusOr<Daemon> StartNode(int slot);
  absl::Status AwaitReady(Daemon& d);
  static absl::StatusOr<Daemon> Spawn(const std::vector<std::string>& argv, const std::string& log);
  static absl::StatusOr<std::string> AwaitLine(const Daemon& d, const std::string& marker,
                                               double seconds);
  absl::Status StartCoordinator(const std::string& listen);

  ScratchDir dir_;
  Daemon coord_;
  std::vector<Daemon> nodes_;
  std::string coordinator_;
  int threads_ = 1;
  int slots_ = 0;
  std::map<int, std::vector<std::string>> node_args_;
  std::vector<std::string> coordinator_args_;
  int starts_ = 0;
};

// A process's peak resident set (VmHWM from /proc) in bytes; 0 when
// unreadable.
uint64_t PeakResidentBytes(int pid);

}  // namespace treeray::testing
