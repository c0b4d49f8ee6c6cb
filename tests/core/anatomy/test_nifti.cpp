#include "anatomy/nifti_io.h"
#include "anatomy/patient.h"
#include "anatomy/phantom_generator.h"
#include "anatomy/tissue_table.h"
#include "common/error.h"
#include "test_util.h"

#include <QtTest/QtTest>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>

using namespace teesim;
using namespace teesim::anatomy;
using teesim::testing::errorOf;
namespace fs = std::filesystem;

namespace {
fs::path tempDir() { return testing::processTempDir(); }

// A small synthetic label map with every required structure.
LabelVolume smallMap() {
    LabelVolume v(Vec3i(40, 40, 60), Vec3(2, 2, 2), Vec3(-40, -40, -60), labels::kSoftTissue);
    for (int k = 0; k < 60; ++k)
        for (int j = 0; j < 40; ++j)
            for (int i = 0; i < 40; ++i) {
                const Vec3 p = v.worldOf(i, j, k);
                if (std::hypot(p.x(), p.y() + 20) < 8) v.at(i, j, k) = labels::kEsophagus;
                else if ((p - Vec3(0, 10, 0)).norm() < 12) v.at(i, j, k) = labels::kAtriumLeft;
                else if ((p - Vec3(-15, 25, -20)).norm() < 12) v.at(i, j, k) = labels::kVentricleLeft;
                else if ((p - Vec3(20, 15, 0)).norm() < 10) v.at(i, j, k) = labels::kAtriumRight;
                else if ((p - Vec3(15, 28, -20)).norm() < 10) v.at(i, j, k) = labels::kVentricleRight;
                else if ((p - Vec3(0, 25, 20)).norm() < 9) v.at(i, j, k) = labels::kAorta;
            }
    return v;
}

} // namespace

class TestNifti : public QObject {
    Q_OBJECT
private Q_SLOTS:
    void roundTripIsExact() {
        const Phantom ph = PhantomGenerator(9).generate();
        for (const char* name : {"p.nii", "p.nii.gz"}) {
            const std::string path = (tempDir() / name).string();
            writeNiftiLabels(path, ph.volume);
            const LabelVolume back = readNiftiLabels(path);
            QCOMPARE(back.dims, ph.volume.dims);
            QVERIFY((back.originMm - ph.volume.originMm).norm() < 1e-4);
            QVERIFY((back.spacingMm - ph.volume.spacingMm).norm() < 1e-6);
            QVERIFY(back.voxels == ph.volume.voxels);
        }
        const std::string path = (tempDir() / "p.nii.gz").string();
        writeLandmarkSidecar(path, ph.landmarks);
        const auto lm = readLandmarkSidecar(path);
        QVERIFY(lm.has_value());
        QVERIFY((lm->lvApex - ph.landmarks.lvApex).norm() < 1e-9);
    }

    void reorientsFlippedAxes() {
        // Rewrite the sform of a written file so that the data's x axis runs right -> left;
        // the reader must give back the same RAS volume with the voxels mirrored in x.
        const LabelVolume v = smallMap();
        const std::string path = (tempDir() / "flipped.nii").string();
        writeNiftiLabels(path, v);
        std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
        const float srowX[4] = {-float(v.spacingMm.x()), 0.0f, 0.0f,
                                float(v.originMm.x() + (v.dims.x() - 1) * v.spacingMm.x())};
        f.seekp(280);
        f.write(reinterpret_cast<const char*>(srowX), sizeof srowX);
        const short sformCode = 1;
        f.seekp(254);
        f.write(reinterpret_cast<const char*>(&sformCode), sizeof sformCode);
        f.close();
        const LabelVolume back = readNiftiLabels(path);
        QCOMPARE(back.dims, v.dims);
        QVERIFY((back.originMm - v.originMm).norm() < 1e-3);
        bool mirrored = true;
        for (int k = 0; k < v.dims.z() && mirrored; ++k)
            for (int j = 0; j < v.dims.y(); ++j)
                for (int i = 0; i < v.dims.x(); ++i)
                    if (back.at(i, j, k) != v.at(v.dims.x() - 1 - i, j, k)) mirrored = false;
        QVERIFY(mirrored);
        QVERIFY(!(back.voxels == v.voxels));  // the map is not symmetric, so this tests something
    }

    void refusesAMapWithoutTheOesophagus() {
        LabelVolume v = smallMap();
        for (auto& x : v.voxels)
            if (x == labels::kEsophagus) x = labels::kSoftTissue;
        const std::string msg = errorOf([&] { Patient::fromLabelVolume("nooes", v); });
        QVERIFY2(msg.find("esophagus") != std::string::npos, msg.c_str());
        LabelVolume w = smallMap();
        for (auto& x : w.voxels)
            if (x == labels::kAorta || x == labels::kVentricleRight) x = labels::kSoftTissue;
        const std::string msg2 = errorOf([&] { Patient::fromLabelVolume("two", w); });
        QVERIFY2(msg2.find("aorta") != std::string::npos && msg2.find("heart_ventricle_right") != std::string::npos, msg2.c_str());
    }

    void acceptsACompleteSmallMap() {
        const auto p = Patient::fromLabelVolume("small", smallMap());
        QVERIFY(p->oesophagus().lengthMm() > 80);
        QVERIFY(!p->meshes().empty());
    }

    void refusesBadHeadersBeforeReadingVoxels() {
        // Mutated headers of a good file: each refused with the field named, none crashes or
        // hangs (a zero dimension crashed the reader, huge ones ran for minutes).
        const fs::path d = tempDir();
        const std::string good = (d / "hdr-good.nii").string();
        writeNiftiLabels(good, smallMap());
        std::string bytes;
        {
            std::ifstream in(good, std::ios::binary);
            bytes.assign(std::istreambuf_iterator<char>(in), {});
        }
        QVERIFY(bytes.size() > 352);
        auto mutated = [&](const char* name, auto edit) {
            std::string b = bytes;
            edit(b);
            const std::string path = (d / name).string();
            std::ofstream(path, std::ios::binary) << b;
            return errorOf([&] { readNiftiLabels(path); });
        };
        auto putI16 = [](std::string& b, size_t at, int16_t v) { std::memcpy(&b[at], &v, 2); };
        auto putF32 = [](std::string& b, size_t at, float v) { std::memcpy(&b[at], &v, 4); };
        // NIfTI-1: dim[8] int16 at 40, datatype int16 at 70, pixdim[8] float at 76, vox_offset float at 108.
        std::string msg = mutated("hdr-zdim0.nii", [&](std::string& b) { putI16(b, 46, 0); });
        QVERIFY2(msg.find("dim[3] = 0") != std::string::npos, msg.c_str());
        msg = mutated("hdr-xdim0.nii", [&](std::string& b) { putI16(b, 42, 0); });
        QVERIFY2(msg.find("dim[1] = 0") != std::string::npos, msg.c_str());
        msg = mutated("hdr-huge.nii", [&](std::string& b) {
            putI16(b, 40, 6);
            for (int i = 1; i <= 6; ++i) putI16(b, size_t(40 + 2 * i), 32767);
        });
        QVERIFY2(msg.find("too large") != std::string::npos, msg.c_str());
        msg = mutated("hdr-spacing.nii", [&](std::string& b) { putF32(b, 80, std::nanf("")); });
        QVERIFY2(msg.find("pixdim[1]") != std::string::npos, msg.c_str());
        msg = mutated("hdr-spacing0.nii", [&](std::string& b) { putF32(b, 84, 0.0f); });
        QVERIFY2(msg.find("pixdim[2]") != std::string::npos, msg.c_str());
        msg = mutated("hdr-offset.nii", [&](std::string& b) { putF32(b, 108, 1e9f); });
        QVERIFY2(msg.find("vox_offset") != std::string::npos || msg.find("truncated") != std::string::npos, msg.c_str());
        msg = mutated("hdr-bigger.nii", [&](std::string& b) { putI16(b, 46, 600); });
        QVERIFY2(msg.find("truncated NIfTI data") != std::string::npos, msg.c_str());
        // The unmutated file still reads.
        QCOMPARE(readNiftiLabels(good).dims, Vec3i(40, 40, 60));
    }

    void refusesMalformedAndTruncatedFiles() {
        const fs::path d = tempDir();
        const std::string garbage = (d / "garbage.nii").string();
        std::ofstream(garbage) << std::string(600, 'x');
        std::string msg = errorOf([&] { readNiftiLabels(garbage); });
        QVERIFY2(!msg.empty() && msg.find(garbage) != std::string::npos, msg.c_str());

        const std::string good = (d / "good.nii").string();
        writeNiftiLabels(good, smallMap());
        const std::string cut = (d / "cut.nii").string();
        {
            std::ifstream in(good, std::ios::binary);
            std::string bytes((std::istreambuf_iterator<char>(in)), {});
            std::ofstream(cut, std::ios::binary) << bytes.substr(0, bytes.size() / 2);
        }
        msg = errorOf([&] { readNiftiLabels(cut); });
        QVERIFY2(!msg.empty() && msg.find(cut) != std::string::npos, msg.c_str());

        const std::string tiny = (d / "tiny.nii").string();
        std::ofstream(tiny) << "abc";
        msg = errorOf([&] { readNiftiLabels(tiny); });
        QVERIFY2(msg.find("truncated") != std::string::npos, msg.c_str());

        msg = errorOf([&] { readNiftiLabels((d / "missing.nii").string()); });
        QVERIFY2(msg.find("no such file") != std::string::npos, msg.c_str());
        msg = errorOf([&] { readNiftiLabels(garbage + ".txt"); });
        QVERIFY(!msg.empty());

        const std::string badSidecar = (d / "bad.nii").string();
        std::ofstream(landmarkSidecarPath(badSidecar)) << "{\"format\": \"tee-landmarks\", \"landmarks\": {\"lv_apex\": [1, 2]}}";
        msg = errorOf([&] { readLandmarkSidecar(badSidecar); });
        QVERIFY2(msg.find("lv_apex") != std::string::npos || msg.find("missing") != std::string::npos, msg.c_str());
    }
};

QTEST_APPLESS_MAIN(TestNifti)
#include "test_nifti.moc"
