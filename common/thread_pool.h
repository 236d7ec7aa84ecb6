// The one small pool of worker threads that runs a parallel-for over
// indices; no other code starts raw threads.
#pragma once

#include <functional>

namespace treeray {

// Runs body(i) for i in [0, count) on `threads` threads (0 = all cores),
// handing out indices dynamically; returns when all are done.
void ParallelFor(int count, int threads, const std::function<void(int index, int worker)>& body);

int DefaultThreadCount();

}  // namespace treeray
