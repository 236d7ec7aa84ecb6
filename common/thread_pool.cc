#include "common/thread_pool.h"

#include <atomic>
#include <thread>
#include <vector>

namespace treeray {

int DefaultThreadCount() {
  const unsigned n = std::thread::hardware_concurrency();
  return n == 0 ? 1 : static_cast<int>(n);
}

void ParallelFor(int count, int threads, const std::function<void(int, int)>& body) {
  if (threads <= 0) threads = DefaultThreadCount();
  threads = std::max(1, std::min(threads, count));
  std::atomic<int> next{0};
  auto run = [&](int worker) {
    for (int i = next.fetch_add(1); i < count; i = next.fetch_add(1)) body(i, worker);
  };
  std::vector<std::thread> pool;
  pool.reserve(threads - 1);
  for (int w = 1; w < threads; ++w) pool.emplace_back(run, w);
  run(0);
  for (std::thread& t : pool) t.join();
}

}  // namespace treeray
