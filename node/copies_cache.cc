#include "node/copies_cache.h"

#include <array>
#include <map>
#include <utility>

#include "absl/synchronization/mutex.h"

namespace treeray {
namespace {

using Key = std::pair<uint64_t, std::vector<std::array<uint64_t, 3>>>;

struct Entry {
  std::weak_ptr<const SlotGeometry> geometry;
  bool building = false;
};

struct State {
  absl::Mutex mu;
  absl::CondVar done;
  std::map<Key, Entry> entries ABSL_GUARDED_BY(mu);
};

State& TheState() {
  static State* state = new State;  // never destroyed: slots may outlive statics' order
  return *state;
}

}  // namespace

absl::StatusOr<std::shared_ptr<const SlotGeometry>> CopiesCache::GetOrBuild(
    uint64_t revision, const std::vector<SlotCopies::Source>& sources, const Build& build) {
  Key key{revision, {}};
  for (const SlotCopies::Source& s : sources)
    key.second.push_back({s.slot, s.elements, s.fingerprint});
  State& st = TheState();
  st.mu.Lock();
  for (;;) {
    auto it = st.entries.find(key);
    if (it == st.entries.end()) break;
    if (std::shared_ptr<const SlotGeometry> held = it->second.geometry.lock()) {
      st.mu.Unlock();
      return held;
    }
    if (!it->second.building) {
      st.entries.erase(it);
      break;
    }
    st.done.Wait(&st.mu);
  }
  for (auto it = st.entries.begin(); it != st.entries.end();)  // what no slot holds now
    it = !it->second.building && it->second.geometry.expired() ? st.entries.erase(it)
                                                               : std::next(it);
  st.entries[key].building = true;
  st.mu.Unlock();
  absl::StatusOr<std::shared_ptr<const SlotGeometry>> built = build();
  st.mu.Lock();
  if (built.ok()) {
    Entry& e = st.entries[key];
    e.building = false;
    e.geometry = *built;
  } else {
    st.entries.erase(key);
  }
  st.done.SignalAll();
  st.mu.Unlock();
  return built;
}

}  // namespace treeray
