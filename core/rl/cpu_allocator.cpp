// A caching CPU allocator for libtorch (internal to core/rl; only c10 headers).
//
// A learner update allocates and frees the same large activation and gradient buffers (up
// to ~17 MB each at batch 256) every time. glibc serves blocks that large with fresh mmap()s
// unless its dynamic threshold has risen, and every fresh block costs a page fault per 4 KiB
// on first touch: measured here, the same update took 392 ms with glibc's defaults and
// 127 ms with glibc's thresholds raised (2 threads). Keeping freed large blocks by size and
// handing them out again makes the update independent of that history.

#include "rl/agent.h"

#include <c10/core/Allocator.h>
#include <c10/core/CPUAllocator.h>
#include <c10/core/alignment.h>

#include <cstdlib>
#include <map>
#include <mutex>
#include <vector>

namespace teesim::rl {

namespace {

constexpr size_t kCachedFromBytes = size_t(1) << 20;    // smaller blocks go to the default allocator
constexpr size_t kRoundBytes = size_t(1) << 16;         // cached sizes are rounded up to 64 KiB
constexpr size_t kMaxCachedBytes = size_t(4) << 30;     // beyond this freed blocks are released

class CachingCpuAllocator final : public c10::Allocator {
public:
    c10::DataPtr allocate(size_t n) const override {
        if (n < kCachedFromBytes) return c10::GetDefaultCPUAllocator()->allocate(n);
        const size_t size = (n + kRoundBytes - 1) / kRoundBytes * kRoundBytes;
        void* p = nullptr;
        {
            std::lock_guard<std::mutex> lock(m_mutex);
            auto it = m_free.find(size);
            if (it != m_free.end() && !it->second.empty()) {
                p = it->second.back();
                it->second.pop_back();
                m_cachedBytes -= size;
            }
        }
        if (!p) {
            p = std::aligned_alloc(c10::gAlignment, size);
            if (!p) throw std::bad_alloc();
        }
        auto* block = new Block{p, size, this};
        return {p, block, &CachingCpuAllocator::release, c10::Device(c10::DeviceType::CPU)};
    }

private:
    struct Block {
        void* ptr;
        size_t size;
        const CachingCpuAllocator* owner;
    };
    static void release(void* ctx) {
        auto* b = static_cast<Block*>(ctx);
        b->owner->giveBack(b->ptr, b->size);
        delete b;
    }
    void giveBack(void* p, size_t size) const {
        {
            std::lock_guard<std::mutex> lock(m_mutex);
            if (m_cachedBytes + size <= kMaxCachedBytes) {
                m_free[size].push_back(p);
                m_cachedBytes += size;
                return;
            }
        }
        std::free(p);
    }
    mutable std::mutex m_mutex;
    mutable std::map<size_t, std::vector<void*>> m_free;  // freed blocks by rounded size
    mutable size_t m_cachedBytes = 0;
};

} // namespace

void installCachingCpuAllocator() {
    // Never destroyed: tensors may be freed during static destruction.
    static CachingCpuAllocator* allocator = new CachingCpuAllocator;
    static std::once_flag once;
    std::call_once(once, [] { c10::SetCPUAllocator(allocator, /*priority=*/1); });
}

} // namespace teesim::rl
