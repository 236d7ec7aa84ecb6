// What a coordinator is set up with: the tree's size, how it reaches its
// nodes, its deadlines and what it logs.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "cluster/channels.h"
#include "common/element_store.h"
#include "common/tree_slots.h"
#include "coordinator/copies_sender.h"
#include "coordinator/work_balance.h"
#include "proto/cluster.pb.h"

namespace treeray {

struct CoordinatorOptions {
  Slot nodes = 1;
  uint64_t capacity = 0;  // elements per slot before balancing; 0 = ceil(E/N)
  ChannelFactory channels = TcpChannels();
  absl::Duration poll_interval = absl::Milliseconds(5);
  // A node that does not answer a poll in this long is taken for dead.
  absl::Duration rpc_deadline = absl::Seconds(3);
  // A frame that lost a node waits this long for a spare or for the node
  // to come back (treeray-coordinator --wait-for-node), then fails naming
  // the slot.
  absl::Duration wait_for_node = absl::Seconds(30);
  // Nodes a frame may lose before it gives up (each costs a re-run).
  int max_recoveries = 8;
  // A registered node not heard from (heartbeat) in this long shows as
  // such in the status; a spare that quiet is dropped. The daemon's nodes
  // register every 5 s; in-process nodes register once.
  absl::Duration heartbeat_timeout = absl::InfiniteDuration();
  bool log = false;
  // Send small upper sets down the tree as read-only copies before a frame
  // (node/slot_copier.h); off only to measure what they save.
  bool copies = true;
  // With `copies`, a scene whose sets take at most this many bytes goes
  // whole to every slot (coordinator/copies_sender.h); 0: ancestors' sets
  // only.
  uint64_t whole_copy_bytes = kWholeSceneCopyBytes;
  // Every slot issues primaries, pixel runs dealt in turn, instead of the
  // camera's slot alone (FrameSetup.spread_primaries); off only to measure.
  bool spread_primaries = true;
  // Work-aware balancing (FrameRequest::balance_work) places the scene
  // again when the weights say the modelled speedup gains this factor
  // (WorkBalance::kMinGain); 0: whenever it is asked.
  double balance_min_gain = WorkBalance::kMinGain;
  // Keep a copy of the latest image (a pass's, a tile's) in activity():
  // for the web view only, which is what asks for it.
  bool keep_latest_image = false;
  // When set and the tree has one slot, placement hands the scene's
  // elements to the slot in this process instead of streaming them
  // (node/slot_placer.h PlaceWhole): nothing a one-slot layout does not need.
  // (Only for a scene whose elements are held: SceneSource::store.)
  std::function<absl::StatusOr<wire::PlaceReply>(std::shared_ptr<const ElementStore>)> place_whole;
};

}  // namespace treeray
