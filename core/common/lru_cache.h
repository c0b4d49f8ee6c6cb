#pragma once
// A small thread-safe least-recently-used cache of values built on demand (patients, their
// simulation contexts). Each key is built once even when several threads ask for it at the
// same time: the others wait for the builder and then share its value.

#include <algorithm>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace teesim {

template <class Value>
class LruCache {
public:
    explicit LruCache(size_t capacity) : m_capacity(std::max<size_t>(1, capacity)) {}

    // The cached value for `key`, or the value `build()` returns (then cached, evicting the
    // least recently used beyond the capacity). An exception from build() reaches the caller
    // and caches nothing.
    template <class Build>
    Value get(const std::string& key, Build&& build) {
        std::shared_ptr<std::mutex> building;
        {
            std::lock_guard lock(m_mutex);
            if (auto hit = findLocked(key)) return *hit;
            auto& slot = m_building[key];
            if (!slot) slot = std::make_shared<std::mutex>();
            building = slot;
        }
        std::lock_guard buildLock(*building);
        {
            std::lock_guard lock(m_mutex);
            if (auto hit = findLocked(key)) return *hit;  // another thread built it meanwhile
        }
        Value value = build();
        std::lock_guard lock(m_mutex);
        m_items.emplace_back(key, value);
        if (m_items.size() > m_capacity) m_items.erase(m_items.begin());
        m_building.erase(key);
        return value;
    }

    // The keys held, least recently used first.
    std::vector<std::string> keys() const {
        std::lock_guard lock(m_mutex);
        std::vector<std::string> k;
        for (const auto& item : m_items) k.push_back(item.first);
        return k;
    }

private:
    std::optional<Value> findLocked(const std::string& key) {
        for (size_t i = 0; i < m_items.size(); ++i)
            if (m_items[i].first == key) {
                auto hit = m_items[i];
                m_items.erase(m_items.begin() + long(i));
                m_items.push_back(hit);
                return hit.second;
            }
        return std::nullopt;
    }

    size_t m_capacity;
    mutable std::mutex m_mutex;
    std::vector<std::pair<std::string, Value>> m_items;  // most recent last
    std::map<std::string, std::shared_ptr<std::mutex>> m_building;
};

} // namespace teesim
