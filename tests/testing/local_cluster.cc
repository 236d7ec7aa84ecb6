#include "tests/testing/local_cluster.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"

namespace treeray::testing {
namespace {

std::string ReadAll(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Waits for `pid` up to `seconds`; true with its exit status when it ended.
bool WaitExit(pid_t pid, double seconds, int* status) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < until) {
    if (waitpid(pid, status, WNOHANG) == pid) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return false;
}

}  // namespace

LocalCluster::~LocalCluster() { Stop(5); }

absl::StatusOr<LocalCluster::Daemon> LocalCluster::Spawn(const std::vector<std::string>& argv,
                                                         const std::string& log) {
  const pid_t pid = fork();
  if (pid < 0) return absl::InternalError("fork failed");
  if (pid == 0) {
    const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
      dup2(fd, STDERR_FILENO);
      dup2(fd, STDOUT_FILENO);
    }
    std::vector<char*> args;
    for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    execv(args[0], args.data());
    _exit(127);
  }
  Daemon d;
  d.pid = pid;
  d.log = log;
  return d;
}

absl::StatusOr<std::string> LocalCluster::AwaitLine(const Daemon& d, const std::string& marker,
                                                    double seconds) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < until) {
    const std::string text = ReadAll(d.log);
    const size_t at = text.find(marker);
    if (at != std::string::npos && text.find('\n', at) != std::string::npos)
      return text.substr(at, text.find('\n', at) - at);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return absl::DeadlineExceededError(
      absl::StrCat(d.log, ": no '", marker, "' within ", seconds, " s:\n", ReadAll(d.log)));
}

absl::Status LocalCluster::StartCoordinator(const std::string& listen) {
  const std::string bin = TREERAY_BIN_DIR;
  std::vector<std::string> argv = {bin + "/treeray-coordinator", "--listen", listen, "--nodes",
                                   std::to_string(slots_)};
  argv.insert(argv.end(), coordinator_args_.begin(), coordinator_args_.end());
  auto c = Spawn(argv, absl::StrCat(dir_.path(), "/coordinator-", ++starts_, ".log"));
  if (!c.ok()) return c.status();
  coord_ = *c;
  auto line = AwaitLine(coord_, "ready on ", 10);
  if (!line.ok()) return line.status();
  // "treeray-coordinator: ready on 127.0.0.1:PORT, waiting ..."
  const size_t at = line->find("ready on ") + 9;
  coordinator_ = line->substr(at, line->find(',', at) - at);
  return absl::OkStatus();
}

absl::Status LocalCluster::RestartCoordinator() {
  if (coord_.pid > 0) {
    kill(coord_.pid, SIGKILL);
    int status = 0;
    WaitExit(coord_.pid, 5, &status);
    coord_.pid = -1;
  }
  return StartCoordinator(coordinator_);
}

absl::Status LocalCluster::Start(int nodes, int threads) {
  slots_ = nodes;
  TR_RETURN_IF_ERROR(StartCoordinator("127.0.0.1:0"));
  threads_ = threads;
  nodes_.resize(nodes);
  for (int k = 1; k <= nodes; ++k) {
    auto n = StartNode(k);
    if (!n.ok()) return n.status();
    nodes_[k - 1] = *n;
  }
  for (Daemon& d : nodes_) TR_RETURN_IF_ERROR(AwaitReady(d));
  return absl::OkStatus();
}

absl::Status LocalCluster::AwaitReady(Daemon& d) {
  auto ready = AwaitLine(d, " ready at ", 10);
  if (!ready.ok()) return ready.status();
  const size_t at = ready->find(" ready at ") + 10;
  d.address = ready->substr(at, ready->find(' ', at) - at);
  return absl::OkStatus();
}

absl::StatusOr<int> LocalCluster::AddSpare() {
  auto n = StartNode(0);
  if (!n.ok()) return n.status();
  nodes_.push_back(*n);
  TR_RETURN_IF_ERROR(AwaitReady(nodes_.back()));
  return static_cast<int>(nodes_.size());
}

int LocalCluster::SlotOf(int node) const {
  const std::string text = ReadAll(nodes_[node - 1].log);
  // The last "slot K of N ready at" or "spare ready at" line.
  const size_t slot_at = text.rfind("treeray-node: slot "),
               spare_at = text.rfind("treeray-node: spare ready at");
  if (slot_at == std::string::npos && spare_at == std::string::npos) return -1;
  if (slot_at == std::string::npos || (spare_at != std::string::npos && spare_at > slot_at))
    return 0;
  int k = -1;
  std::sscanf(text.c_str() + slot_at, "treeray-node: slot %d", &k);
  return k;
}

absl::StatusOr<LocalCluster::Daemon> LocalCluster::StartNode(int slot) {
  const std::string bin = TREERAY_BIN_DIR;
  std::vector<std::string> argv = {bin + "/treeray-node",   "--listen",   "127.0.0.1:0",
                                   "--coordinator",         coordinator_, "--threads",
                                   std::to_string(threads_)};
  if (slot > 0) argv.insert(argv.end(), {"--slot", std::to_string(slot)});
  if (auto it = node_args_.find(slot); it != node_args_.end())
    argv.insert(argv.end(), it->second.begin(), it->second.end());
  auto d = Spawn(argv, absl::StrCat(dir_.path(), "/node", slot, "-", ++starts_, ".log"));
  if (d.ok()) d->slot = slot;
  return d;
}

absl::Status LocalCluster::Restart(int slot) {
  Kill(slot);
  auto n = StartNode(nodes_[slot - 1].slot);
  if (!n.ok()) return n.status();
  TR_RETURN_IF_ERROR(AwaitReady(*n));
  nodes_[slot - 1] = *n;
  return absl::OkStatus();
}

void LocalCluster::Kill(int slot) {
  Daemon& d = nodes_[slot - 1];
  if (d.pid <= 0) return;
  kill(d.pid, SIGKILL);
  int status = 0;
  WaitExit(d.pid, 5, &status);
  d.pid = -1;
}

void LocalCluster::Pause(int slot) {
  if (nodes_[slot - 1].pid > 0) kill(nodes_[slot - 1].pid, SIGSTOP);
}

void LocalCluster::Resume(int slot) {
  if (nodes_[slot - 1].pid > 0) kill(nodes_[slot - 1].pid, SIGCONT);
}

bool LocalCluster::Stop(double seconds) {
  bool clean = true;
  std::vector<Daemon*> all;
  for (Daemon& d : nodes_) all.push_back(&d);
  all.push_back(&coord_);
  for (Daemon* d : all)
    if (d->pid > 0) kill(d->pid, SIGTERM);
  for (Daemon* d : all) {
    if (d->pid <= 0) continue;
    int status = 0;
    const std::string who = d == &coord_ ? "the coordinator" : absl::StrCat("node ", d->address);
    if (!WaitExit(d->pid, seconds, &status)) {
      kill(d->pid, SIGKILL);
      WaitExit(d->pid, 5, &status);
      std::fprintf(stderr, "%s did not exit within %.0f s of SIGTERM\n", who.c_str(), seconds);
      clean = false;
    } else if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
      std::fprintf(stderr, "%s exited with %s %d; its log:\n%s\n", who.c_str(),
                   WIFEXITED(status) ? "status" : "signal",
                   WIFEXITED(status) ? WEXITSTATUS(status) : WTERMSIG(status),
                   ReadAll(d->log).c_str());
      clean = false;
    }
    d->pid = -1;
  }
  return clean;
}

std::string LocalCluster::Log(int slot) const {
  return ReadAll(slot == 0 ? coord_.log : nodes_[slot - 1].log);
}

uint64_t PeakResidentBytes(int pid) {
  std::ifstream in(absl::StrCat("/proc/", pid, "/status"));
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmHWM:", 0) == 0) return std::stoull(line.substr(6)) * 1024;
  return 0;
}

}  // namespace treeray::testing
