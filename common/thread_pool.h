// A parallel-for over indices, for work that is done when the loop is; the
// node daemon's long-lived tracing workers are NodeServiceImpl's own.
#pragma once

#include <functional>

namespace treeray {

// Runs body(i) for i in [0, count) on `threads` threads (0 = all cores),
// handing out indices dynamically; returns when all are done.
void ParallelFor(int count, int threads, const std::function<void(int index, int worker)>& body);

int DefaultThreadCount();

}  // namespace treeray
