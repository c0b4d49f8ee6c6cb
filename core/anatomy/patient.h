#pragma once
// A patient: label volume, one surface mesh per structure, the oesophagus centreline and
// named landmarks. Immutable once built; shared between threads as shared_ptr<const Patient>.

#include "anatomy/centreline.h"
#include "anatomy/label_volume.h"
#include "anatomy/landmarks.h"
#include "anatomy/mesh.h"

#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace teesim::anatomy {

struct MeshOptions {
    double smoothingSigmaVoxels = 0.65; // Gaussian blur of each structure's mask before the isosurface
    double clusterSpacingMm = 2.5;      // decimation grid (quadric clustering); 0 keeps every triangle
    int keepBelowTriangles = 20000;     // smaller surfaces (valves, thin vessels) are kept whole
    void validate() const;
};

// Structures a label map must contain to be a usable patient.
const std::vector<uint8_t>& requiredStructures();

class Patient {
public:
    // Assembles a patient from parts (no checks beyond invariants).
    Patient(std::string id, LabelVolume volume, std::vector<TriangleMesh> meshes,
            Centreline oesophagus, Landmarks landmarks, std::vector<int16_t> huVoxels = {});

    // Builds a patient from a label map: checks the required structures (throws teesim::Error
    // naming the missing ones), derives the oesophagus centreline from its label, extracts
    // the meshes, and derives the landmarks unless given. huVoxels: the patient's CT on the
    // label grid (HU), or empty.
    static std::shared_ptr<const Patient> fromLabelVolume(std::string id, LabelVolume volume,
                                                          std::optional<Landmarks> landmarks = {},
                                                          const MeshOptions& meshOptions = {},
                                                          std::vector<int16_t> huVoxels = {});

    const std::string& id() const { return m_id; }
    const LabelVolume& labels() const { return m_volume; }
    const std::vector<TriangleMesh>& meshes() const { return m_meshes; }
    const Centreline& oesophagus() const { return m_oesophagus; }
    const Landmarks& landmarks() const { return m_landmarks; }
    // The CT on the label grid (HU, same indexing as labels().voxels); empty without one.
    const std::vector<int16_t>& huVoxels() const { return m_hu; }
    bool hasCt() const { return !m_hu.empty(); }

    bool hasStructure(uint8_t label) const { return m_present[label]; }
    size_t triangleCount() const;
    // Approximate resident size of the patient's data (volume + meshes), bytes.
    size_t memoryBytes() const;

private:
    std::string m_id;
    LabelVolume m_volume;
    std::vector<TriangleMesh> m_meshes;
    Centreline m_oesophagus;
    Landmarks m_landmarks;
    std::vector<int16_t> m_hu;
    std::array<bool, 256> m_present{};
};

using PatientPtr = std::shared_ptr<const Patient>;

// The probe's path in a label map: tracked from the top of the oesophagus label through
// cross-section centroids down the oesophagus and on into the stomach where it is labelled,
// smoothed; lumen radius from the oesophagus's cross-section. Throws if it is absent.
Centreline extractCentreline(const LabelVolume& volume);

// One smoothed, decimated mesh per label present (except background and soft tissue).
std::vector<TriangleMesh> extractMeshes(const LabelVolume& volume, const MeshOptions& options);

} // namespace teesim::anatomy
