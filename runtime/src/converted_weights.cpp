#include "converted_weights.h"

#include <algorithm>
#include <new>

#include "memory_lock.h"

namespace osmi::detail {

// Not advised as huge pages (unlike the arena): with Debian's THP defrag = madvise, the first
// touches of the paper model's 1.14 GB of Winograd weights then waited on direct compaction, and
// session start-up took 1.9-2.1 s instead of 0.7-0.9 s (measured side by side, 2 threads).
WeightBuffer::WeightBuffer(size_t floats) : n_(floats) {
  p_ = static_cast<float*>(::operator new(std::max<size_t>(floats, 1) * sizeof(float), std::align_val_t(64)));
}

WeightBuffer::~WeightBuffer() {
  // Freed memory leaves any lock with it only when it is unmapped; unlock first either way.
  if (locks_ > 0) unlock_region(p_, bytes());
  ::operator delete(p_, std::align_val_t(64));
}

Status WeightBuffer::lock() {
  std::lock_guard<std::mutex> g(mu_);
  if (locks_ == 0) {
    Status locked = lock_region(p_, bytes(), "converted weights");
    if (!locked.ok()) return locked;
  }
  ++locks_;
  return Status::Ok();
}

void WeightBuffer::unlock() {
  std::lock_guard<std::mutex> g(mu_);
  if (locks_ > 0 && --locks_ == 0) unlock_region(p_, bytes());
}

std::shared_ptr<WeightBuffer> ConvertedWeightCache::get(int tensor, int layout, size_t floats,
                                                        const std::function<void(float*)>& fill) {
  std::lock_guard<std::recursive_mutex> g(mu_);
  const Key key{tensor, layout};
  if (auto it = entries_.find(key); it != entries_.end())
    if (std::shared_ptr<WeightBuffer> live = it->second.lock()) return live;
  auto fresh = std::make_unique<WeightBuffer>(floats);  // may throw: nothing is registered yet
  fill(fresh->data());
  // The last holder's release drops the entry too, so no Session leaves anything behind. If
  // making the control block or the map node throws, the deleter runs here, on this thread,
  // under the (recursive) lock.
  WeightBuffer* raw = fresh.release();
  std::shared_ptr<WeightBuffer> made(raw, [this, key](WeightBuffer* b) {
    forget(key);
    delete b;
  });
  entries_[key] = made;
  return made;
}

void ConvertedWeightCache::forget(const Key& key) {
  std::lock_guard<std::recursive_mutex> g(mu_);
  auto it = entries_.find(key);
  if (it != entries_.end() && it->second.expired()) entries_.erase(it);
}

}  // namespace osmi::detail
