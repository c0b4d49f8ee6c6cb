#include "common/thread_pool.h"

namespace teesim {

ThreadPool::ThreadPool(int threads) {
    for (int i = 0; i < threads; ++i) m_workers.emplace_back([this] { workerLoop(); });
}

ThreadPool::~ThreadPool() {
    {
        std::lock_guard lock(m_mutex);
        m_stop = true;
    }
    m_wake.notify_all();
    for (auto& t : m_workers) t.join();
}

void ThreadPool::runTasks() {
    for (;;) {
        int i;
        const std::function<void(int)>* fn;
        {
            std::lock_guard lock(m_mutex);
            if (m_next >= m_count) return;
            i = m_next++;
            fn = m_fn;
        }
        try {
            (*fn)(i);
        } catch (...) {
            std::lock_guard lock(m_mutex);
            if (!m_error) m_error = std::current_exception();
        }
        std::lock_guard lock(m_mutex);
        if (--m_pending == 0) m_done.notify_all();
    }
}

void ThreadPool::workerLoop() {
    long seen = 0;
    for (;;) {
        {
            std::unique_lock lock(m_mutex);
            m_wake.wait(lock, [&] { return m_stop || m_generation != seen; });
            if (m_stop) return;
            seen = m_generation;
        }
        runTasks();
    }
}

void ThreadPool::parallelFor(int n, const std::function<void(int)>& fn) {
    if (n <= 0) return;
    {
        std::lock_guard lock(m_mutex);
        m_fn = &fn;
        m_count = n;
        m_next = 0;
        m_pending = n;
        m_error = nullptr;
        ++m_generation;
    }
    m_wake.notify_all();
    runTasks();
    std::unique_lock lock(m_mutex);
    m_done.wait(lock, [&] { return m_pending == 0; });
    m_fn = nullptr;
    if (m_error) std::rethrow_exception(m_error);
}

} // namespace teesim
