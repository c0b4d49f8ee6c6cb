#pragma once
// The Embree scene of one patient: every structure's surface mesh in one BVH, built once.
// Private to usim (only usim includes Embree headers; this header keeps them out too).

#include "anatomy/mesh.h"
#include "usim/simulator.h"

#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace teesim::usim {

// One interface crossing along a ray.
struct RayHit {
    float tMm = 0.0f;          // distance from the ray origin
    float cosIncidence = 1.0f; // |cos| of the angle between the ray and the surface normal
};

class EmbreeScene {
public:
    // Throws teesim::Error on a malformed mesh or an Embree error (reported by its callback).
    // `under`, when given, is traced with this scene as if its surfaces were part of it: the
    // scenes of a beating heart's phases hold the moving surfaces and share one of the still ones.
    explicit EmbreeScene(const std::vector<anatomy::TriangleMesh>& meshes, SceneQuality quality = SceneQuality::High,
                         std::shared_ptr<const EmbreeScene> under = nullptr);
    ~EmbreeScene();
    EmbreeScene(const EmbreeScene&) = delete;
    EmbreeScene& operator=(const EmbreeScene&) = delete;

    // Every surface crossing in (0, tMaxMm] along a ray (dir unit length), sorted by
    // distance; crossings closer than mergeMm to the previous kept one are dropped (two
    // neighbouring structures both have a surface at a shared boundary). Returns the count
    // written to `out` (at most `capacity`; the nearest ones are kept). Thread-safe.
    int traceAll(const float org[3], const float dir[3], float tMaxMm, float mergeMm,
                 RayHit* out, int capacity) const;

    int triangleCount() const { return m_triangles + (m_under ? m_under->triangleCount() : 0); }
    bool usesFilterFunction() const { return m_useFilter; }

    // Called by Embree's device error callback.
    void reportError(int code, const char* message);

private:
    void throwIfError(const char* what);
    // This scene's raw crossings (and `under`'s) into the collecting context (embree_scene.cpp).
    void collect(void* context, const float org[3], const float dir[3], float tMaxMm) const;

    struct Handles;
    std::unique_ptr<Handles> m_h;
    std::shared_ptr<const EmbreeScene> m_under;
    int m_triangles = 0;
    bool m_useFilter = true;
    std::mutex m_errorMutex;
    std::string m_firstError;
};

} // namespace teesim::usim
