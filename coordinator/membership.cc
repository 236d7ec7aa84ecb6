#include "coordinator/membership.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/log_line.h"
#include "coordinator/node_calls.h"

namespace treeray {

Membership::Membership(const CoordinatorOptions& options) : options_(options) {
  absl::MutexLock lock(&mu_);
  members_.resize(options_.nodes);
}

absl::StatusOr<Slot> Membership::Register(const std::string& address, Slot wanted,
                                          uint64_t memory_bytes) {
  if (address.empty()) return absl::InvalidArgumentError("register: empty address");
  absl::MutexLock lock(&mu_);
  const Slot n = static_cast<Slot>(members_.size());
  if (wanted > n)
    return absl::InvalidArgumentError(absl::StrCat(
        "register: slot ", wanted, " is not a slot of this ", n, "-node tree (", address, ")"));
  const absl::Time now = absl::Now();
  if (wanted == 0) {
    for (Slot k = 1; k <= n && wanted == 0; ++k)
      if (members_[k - 1].address == address) wanted = k;  // the same node again
    for (Slot k = 1; k <= n && wanted == 0; ++k)
      if (members_[k - 1].address.empty()) wanted = k;
    if (wanted == 0) {
      // Every slot is taken: a spare, until a frame loses a node.
      DropQuietSpares(now);
      auto it = std::find_if(spares_.begin(), spares_.end(),
                             [&](const Member& m) { return m.address == address; });
      if (it == spares_.end()) {
        Member& m = spares_.emplace_back();
        m.address = address;
        m.stub = wire::NodeService::NewStub(options_.channels(address));
        it = spares_.end() - 1;
        if (options_.log) LogF("treeray-coordinator", "spare registered at %s\n", address.c_str());
      }
      it->memory_bytes = memory_bytes;
      it->last_seen = now;
      return 0;
    }
  }
  // A spare that names a slot leaves the spares.
  std::erase_if(spares_, [&](const Member& m) { return m.address == address; });
  Member& m = members_[wanted - 1];
  m.memory_bytes = memory_bytes;
  m.last_seen = now;
  if (m.address == address) return wanted;  // a heartbeat: nothing changed
  if (options_.log)
    LogF("treeray-coordinator", "slot %u %s %s\n", wanted,
         m.address.empty() ? "registered at" : "re-registered at", address.c_str());
  m.address = address;
  m.stub = wire::NodeService::NewStub(options_.channels(address));
  m.placed_version = 0;  // a (re)started node holds nothing
  return wanted;
}

void Membership::DropQuietSpares(absl::Time now) {
  const absl::Time stale = now - options_.heartbeat_timeout;
  std::erase_if(spares_, [&](const Member& m) { return m.last_seen < stale; });
}

std::vector<Member> Membership::Members() const {
  absl::MutexLock lock(&mu_);
  return members_;
}

std::vector<std::string> Membership::LiveSpares() const {
  absl::MutexLock lock(&mu_);
  const absl::Time now = absl::Now();
  std::vector<std::string> out;
  for (const Member& m : spares_)
    if (now - m.last_seen < options_.heartbeat_timeout) out.push_back(m.address);
  return out;
}

absl::Status Membership::CheckRegistered() const {
  absl::MutexLock lock(&mu_);
  std::vector<std::string> missing;
  for (size_t i = 0; i < members_.size(); ++i)
    if (members_[i].address.empty()) missing.push_back(absl::StrCat(i + 1));
  if (!missing.empty())
    return absl::UnavailableError(
        absl::StrCat("cluster has ", members_.size() - missing.size(), " of ", members_.size(),
                     " nodes; slots not registered: ", absl::StrJoin(missing, ", ")));
  return absl::OkStatus();
}

void Membership::MarkPlaced(const std::vector<std::shared_ptr<wire::NodeService::Stub>>& stubs,
                            uint64_t version) {
  absl::MutexLock lock(&mu_);
  for (size_t i = 0; i < members_.size() && i < stubs.size(); ++i)
    if (members_[i].stub == stubs[i]) members_[i].placed_version = version;
}

std::string Membership::Where(Slot k) const {
  absl::MutexLock lock(&mu_);
  const std::string& a = k >= 1 && k <= members_.size() ? members_[k - 1].address : std::string();
  return absl::StrCat("slot ", k, " (", a.empty() ? "not registered" : a, ")");
}

absl::Status Membership::NodeError(Slot k, const std::string& step, const grpc::Status& st) const {
  return NodeStepError(Where(k), step, st);
}

std::vector<std::pair<Slot, std::string>> Membership::LostSlots() const {
  // Every member at once, briefly: gone is unreachable, or back at its
  // address but holding no scene (it restarted).
  std::vector<std::shared_ptr<wire::NodeService::Stub>> held;
  std::vector<std::string> addresses;
  std::vector<uint64_t> placed;
  {
    absl::MutexLock lock(&mu_);
    for (const Member& m : members_) {
      held.push_back(m.stub);
      addresses.push_back(m.address);
      placed.push_back(m.placed_version);
    }
  }
  std::vector<Slot> all;
  for (Slot k = 1; k <= held.size(); ++k)
    if (held[k - 1]) all.push_back(k);
  std::vector<wire::NodeStatus> states;
  const wire::Empty empty;
  const std::vector<grpc::Status> rpcs =
      CallEach(all, CallContexts(all.size(), absl::Seconds(1)), states,
               [&](Slot k, grpc::ClientContext* ctx, grpc::CompletionQueue* cq) {
                 return held[k - 1]->AsyncGetStatus(ctx, empty, cq);
               });
  std::vector<std::pair<Slot, std::string>> lost;
  for (size_t i = 0; i < all.size(); ++i) {
    const Slot k = all[i];
    // Back but empty: never configured since it started (a node that was
    // configured for a newer scene and not yet placed is not lost).
    const bool restarted = rpcs[i].ok() && placed[k - 1] != 0 && states[i].scene_version() == 0;
    if (!rpcs[i].ok() || restarted) lost.emplace_back(k, addresses[k - 1]);
  }
  return lost;
}

absl::StatusOr<std::string> Membership::ReplaceNode(Slot k, const std::string& lost_address,
                                                    absl::Duration wait) {
  const absl::Time until = absl::Now() + wait;
  for (;;) {
    std::shared_ptr<wire::NodeService::Stub> own;
    std::string own_address;
    Member spare;
    bool have_spare = false;
    {
      absl::MutexLock lock(&mu_);
      own = members_[k - 1].stub;
      own_address = members_[k - 1].address;
      DropQuietSpares(absl::Now());
      if (!spares_.empty()) {
        spare = std::move(spares_.front());
        spares_.erase(spares_.begin());
        have_spare = true;
      }
    }
    auto alive = [](wire::NodeService::Stub* stub) {
      wire::NodeStatus st;
      auto ctx = CallContext(absl::Seconds(1));
      return stub->GetStatus(ctx.get(), wire::Empty(), &st).ok();
    };
    // The slot's own node, back (restarted in place, or registered again
    // for this slot at another address): it is refilled as it is.
    if (own && alive(own.get())) {
      if (have_spare) {
        absl::MutexLock lock(&mu_);
        spares_.insert(spares_.begin(), std::move(spare));
      }
      return own_address == lost_address
                 ? absl::StrCat("its node returned at ", own_address)
                 : absl::StrCat("its node returned at ", own_address, " (was ", lost_address, ")");
    }
    if (have_spare && alive(spare.stub.get())) {
      absl::MutexLock lock(&mu_);
      Member& m = members_[k - 1];
      if (m.stub != own) {  // the slot registered anew meanwhile: use that, keep the spare
        spares_.insert(spares_.begin(), std::move(spare));
        continue;
      }
      const std::string address = spare.address;
      m = std::move(spare);
      m.placed_version = 0;
      return absl::StrCat("refilled from spare ", address);
    }
    if (absl::Now() >= until)
      return absl::UnavailableError(absl::StrCat(
          "slot ", k, " (", lost_address, ") was lost and no spare or returning node came within ",
          absl::FormatDuration(wait)));
    absl::SleepFor(absl::Milliseconds(100));
  }
}

}  // namespace treeray
