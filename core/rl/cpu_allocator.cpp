// A caching CPU allocator for libtorch (internal to core/rl; only c10 headers).
//
// A learner update allocates and frees the same large activation and gradient buffers (up
// to ~17 MB each at batch 256) every time. glibc serves blocks that large with fresh mmap()s
// unless its dynamic threshold has risen, and every fresh block costs a page fault per 4 KiB
// on first touch: the same update took three times as long with glibc's defaults as with its
// thresholds raised (README, "Learner speed"). Keeping freed large blocks by size and
// handing them out again makes the update independent of that history.

#include "rl/agent.h"

#include <c10/core/Allocator.h>
#include <c10/core/CPUAllocator.h>
#include <c10/core/alignment.h>

#include <algorithm>
#include <cstdlib>
#include <map>
#include <mutex>
#include <vector>

namespace teesim::rl {

namespace {

constexpr size_t kCachedFromBytes = size_t(1) << 20;    // smaller blocks are freed at once
constexpr size_t kRoundBytes = size_t(1) << 16;         // cached sizes are rounded up to 64 KiB
constexpr size_t kMaxCachedBytes = size_t(4) << 30;     // beyond this freed blocks are released
constexpr size_t kHeaderBytes = c10::gAlignment;        // a block's size, stored in front of its data

// Every block carries its size in a header, so the one deleter (raw_deleter: libtorch's
// raw_allocate/raw_deallocate users need it) knows where a block goes back to.
class CachingCpuAllocator final : public c10::Allocator {
public:
    c10::DataPtr allocate(size_t n) const override {
        void* data = allocateRaw(n);
        return {data, data, &CachingCpuAllocator::release, c10::Device(c10::DeviceType::CPU)};
    }
    c10::DeleterFnPtr raw_deleter() const override { return &CachingCpuAllocator::release; }
    static CachingCpuAllocator& instance() {
        // Never destroyed: tensors may be freed during static destruction.
        static CachingCpuAllocator* a = new CachingCpuAllocator;
        return *a;
    }

private:
    static size_t blockBytes(size_t n) {
        const size_t round = n >= kCachedFromBytes ? kRoundBytes : c10::gAlignment;
        return (std::max<size_t>(n, 1) + round - 1) / round * round + kHeaderBytes;
    }
    void* allocateRaw(size_t n) const {
        const size_t size = blockBytes(n);
        void* base = nullptr;
        if (size >= kCachedFromBytes) {
            std::lock_guard<std::mutex> lock(m_mutex);
            auto it = m_free.find(size);
            if (it != m_free.end() && !it->second.empty()) {
                base = it->second.back();
                it->second.pop_back();
                m_cachedBytes -= size;
            }
        }
        if (!base) {
            base = std::aligned_alloc(c10::gAlignment, size);
            if (!base) throw std::bad_alloc();
            *static_cast<size_t*>(base) = size;
        }
        return static_cast<char*>(base) + kHeaderBytes;
    }
    static void release(void* data) {
        if (!data) return;
        void* base = static_cast<char*>(data) - kHeaderBytes;
        const size_t size = *static_cast<size_t*>(base);
        if (size >= kCachedFromBytes) {
            CachingCpuAllocator& a = instance();
            std::lock_guard<std::mutex> lock(a.m_mutex);
            if (a.m_cachedBytes + size <= kMaxCachedBytes) {
                a.m_free[size].push_back(base);
                a.m_cachedBytes += size;
                return;
            }
        }
        std::free(base);
    }
    mutable std::mutex m_mutex;
    mutable std::map<size_t, std::vector<void*>> m_free;  // freed blocks (their bases) by size
    mutable size_t m_cachedBytes = 0;
};

} // namespace

void installCachingCpuAllocator() {
    static std::once_flag once;
    std::call_once(once, [] { c10::SetCPUAllocator(&CachingCpuAllocator::instance(), /*priority=*/1); });
}

} // namespace teesim::rl
