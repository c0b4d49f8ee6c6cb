#pragma once
// A fixed pool of worker threads with a blocking parallelFor, for stepping many
// environments at once. One pool per owner; not re-entrant.

#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace teesim {

class ThreadPool {
public:
    // threads = 0 runs everything on the calling thread.
    explicit ThreadPool(int threads);
    ~ThreadPool();
    ThreadPool(const ThreadPool&) = delete;
    ThreadPool& operator=(const ThreadPool&) = delete;

    int threads() const { return int(m_workers.size()); }
    // Calls fn(i) for i in [0, n) across the workers (and the caller); returns when all are
    // done. The first exception thrown by fn is rethrown here.
    void parallelFor(int n, const std::function<void(int)>& fn);

private:
    void workerLoop();
    void runTasks();

    std::vector<std::thread> m_workers;
    std::mutex m_mutex;
    std::condition_variable m_wake, m_done;
    const std::function<void(int)>* m_fn = nullptr;
    int m_count = 0, m_next = 0, m_pending = 0;
    long m_generation = 0;
    bool m_stop = false;
    std::exception_ptr m_error;
};

} // namespace teesim
