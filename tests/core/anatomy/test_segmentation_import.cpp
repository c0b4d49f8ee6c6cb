// Real patients' segmentations: TotalSegmentator mask folders and multilabel maps in, this
// project's label maps recognised, everything else refused with what to give instead.

#include "anatomy/nifti_io.h"
#include "anatomy/patient.h"
#include "anatomy/phantom_generator.h"
#include "anatomy/segmentation_export.h"
#include "anatomy/segmentation_import.h"
#include "anatomy/tissue_table.h"
#include "common/error.h"
#include "dicom_writer.h"
#include "test_util.h"

#include <QtTest/QtTest>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>

using namespace teesim;
using namespace teesim::anatomy;
using teesim::testing::errorOf;
namespace fs = std::filesystem;

namespace {

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

// Composes a multilabel map of one task from its exported mask folder, as TotalSegmentator's
// --ml option writes it (one class per voxel, later classes over earlier ones).
LabelVolume multilabelFromFolder(const fs::path& folder, const ClassMap& map) {
    LabelVolume out;
    for (const auto& [id, name] : map.classes) {
        const LabelVolume mask = readNiftiLabels((folder / (name + ".nii.gz")).string());
        if (out.voxels.empty()) out = LabelVolume(mask.dims, mask.spacingMm, mask.originMm, 0);
        for (size_t i = 0; i < mask.voxels.size(); ++i)
            if (mask.voxels[i]) out.voxels[i] = uint8_t(id);
    }
    return out;
}

std::string sourceOf(const ImportedSegmentation& s, uint8_t label) {
    for (const auto& src : s.sources)
        if (src.label == label) return src.origin;
    return "";
}

// Rewrites an uncompressed .nii file's qform_code and sform_code to 0 (no orientation).
void dropOrientation(const std::string& path) {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    const int16_t zero = 0;
    f.seekp(252);
    f.write(reinterpret_cast<const char*>(&zero), 2);
    f.write(reinterpret_cast<const char*>(&zero), 2);
}

std::map<std::string, std::pair<uintmax_t, fs::file_time_type>> snapshot(const fs::path& dir) {
    std::map<std::string, std::pair<uintmax_t, fs::file_time_type>> s;
    for (const auto& e : fs::recursive_directory_iterator(dir))
        if (e.is_regular_file()) s[e.path().string()] = {e.file_size(), e.last_write_time()};
    return s;
}

} // namespace

class TestSegmentationImport : public QObject {
    Q_OBJECT
    QTemporaryDir m_tmp;
    fs::path m_dir;     // the export of m_phantom: total/, heartchambers_highres/, tee_extras/
    Phantom m_phantom;  // LAA labelled, so every class of both tasks is exercised

    ImportedSegmentation importFolders(std::initializer_list<const char*> names, const std::string& ct = "") const {
        ImportOptions o;
        for (const char* n : names) o.paths.push_back((m_dir / n).string());
        o.ctPath = ct;
        return importSegmentation(o);
    }

private Q_SLOTS:
    void initTestCase() {
        PhantomConfig c;
        c.labelAppendage = true;
        m_phantom = PhantomGenerator(11, c).generate();
        m_dir = fs::path(m_tmp.path().toStdString()) / "P";
        exportTotalSegmentator(m_phantom.volume, m_dir.string());
        NiftiWriteOptions w;
        w.orientation = NiftiOrientation::Lps;
        w.description = "synthetic CT";
        writeNiftiInt16((m_dir / "ct.nii.gz").string(), m_phantom.volume, syntheticCt(m_phantom.volume, 5), w);
    }

    void exportHasTheTasksFileNames() {
        QCOMPARE(int(std::distance(fs::directory_iterator(m_dir / "total"), fs::directory_iterator())), 117);
        QCOMPARE(int(std::distance(fs::directory_iterator(m_dir / "heartchambers_highres"), fs::directory_iterator())), 7);
        for (const char* f : {"total/esophagus.nii.gz", "total/heart.nii.gz", "total/atrial_appendage_left.nii.gz",
                              "total/lung_middle_lobe_right.nii.gz", "total/vertebrae_T7.nii.gz", "total/kidney_right.nii.gz",
                              "heartchambers_highres/heart_myocardium.nii.gz", "heartchambers_highres/pulmonary_artery.nii.gz"})
            QVERIFY2(fs::exists(m_dir / f), f);
        // Stored as a CT scanner stores it (LPS), yet read back in place.
        const NiftiImage img = readNiftiImage((m_dir / "total/esophagus.nii.gz").string());
        QVERIFY(img.worldFromIndex(0, 0) < 0 && img.worldFromIndex(1, 1) < 0);
    }

    void exportThenImportGivesTheSameLabelImage() {
        const ImportedSegmentation s = importFolders({"total", "heartchambers_highres", "tee_extras"});
        QCOMPARE(s.volume.dims, m_phantom.volume.dims);
        QVERIFY((s.volume.originMm - m_phantom.volume.originMm).norm() < 1e-3);
        QVERIFY((s.volume.spacingMm - m_phantom.volume.spacingMm).norm() < 1e-6);
        size_t differ = 0;
        for (size_t i = 0; i < s.volume.voxels.size(); ++i) differ += s.volume.voxels[i] != m_phantom.volume.voxels[i];
        QCOMPARE(differ, size_t(0));
        QVERIFY2(contains(sourceOf(s, labels::kAtrialAppendageLeft), "file total/atrial_appendage_left.nii.gz"),
                 sourceOf(s, labels::kAtrialAppendageLeft).c_str());
        QVERIFY(contains(sourceOf(s, labels::kValveMitral), "file tee_extras/valve_mitral.nii.gz"));
        QVERIFY(contains(sourceOf(s, labels::kLungRight), "lung_middle_lobe_right"));
        // The top folder finds its task subfolders.
        ImportOptions top;
        top.paths = {m_dir.string()};
        QVERIFY(importSegmentation(top).volume == s.volume);
    }

    void totalSegmentatorAloneDerivesValvesAndWalls() {
        const ImportedSegmentation s = importFolders({"total", "heartchambers_highres"});
        const auto h = s.volume.histogram();
        for (uint8_t l : {labels::kValveMitral, labels::kValveTricuspid, labels::kValveAortic, labels::kHeartWall}) {
            QVERIFY2(h[l] * s.volume.voxelVolumeMl() > 0.5, TissueTable::defaultTable()[l].name.c_str());
            QVERIFY2(contains(sourceOf(s, l), "derived"), sourceOf(s, l).c_str());
        }
        // The derived mitral valve sits in the phantom's mitral orifice: its centre within the
        // annulus radius of the annulus centre.
        Vec3 sum = Vec3::Zero();
        size_t n = 0;
        for (int k = 0; k < s.volume.dims.z(); ++k)
            for (int j = 0; j < s.volume.dims.y(); ++j)
                for (int i = 0; i < s.volume.dims.x(); ++i)
                    if (s.volume.at(i, j, k) == labels::kValveMitral) {
                        sum += s.volume.worldOf(i, j, k);
                        ++n;
                    }
        const double offMm = (sum / double(n) - m_phantom.landmarks.mitralCentre).norm();
        QVERIFY2(offMm < m_phantom.parameters.mitralRadiusMm,
                 qPrintable(QString("derived mitral valve %1 mm from the phantom's annulus centre (radius %2 mm)")
                                .arg(offMm)
                                .arg(m_phantom.parameters.mitralRadiusMm)));
        // The chambers are read as given (the LAA apart, from atrial_appendage_left).
        for (uint8_t l : {labels::kAtriumLeft, labels::kVentricleLeft, labels::kAtrialAppendageLeft, labels::kEsophagus, labels::kAorta}) {
            size_t same = 0, total = 0;
            for (size_t i = 0; i < s.volume.voxels.size(); ++i)
                if (m_phantom.volume.voxels[i] == l) {
                    ++total;
                    same += s.volume.voxels[i] == l;
                }
            QVERIFY2(double(same) > 0.85 * double(total), TissueTable::defaultTable()[l].name.c_str());
        }
        // Without atrial_appendage_left the appendage is part of the LA.
        const fs::path noLaa = fs::path(m_tmp.path().toStdString()) / "no_laa";
        fs::create_directories(noLaa);
        fs::copy(m_dir / "total", noLaa / "total");
        fs::remove(noLaa / "total" / "atrial_appendage_left.nii.gz");
        ImportOptions o;
        o.paths = {(noLaa / "total").string(), (m_dir / "heartchambers_highres").string()};
        const ImportedSegmentation w = importSegmentation(o);
        QCOMPARE(w.volume.histogram()[labels::kAtrialAppendageLeft], size_t(0));
        QVERIFY(contains(sourceOf(w, labels::kAtriumLeft), "the LAA is part of it"));
    }

    void multilabelMapsWithEachClassMap() {
        const fs::path d = fs::path(m_tmp.path().toStdString());
        NiftiWriteOptions foreign;
        foreign.description = "";
        const LabelVolume total = multilabelFromFolder(m_dir / "total", ClassMap::load("total"));
        const LabelVolume hc = multilabelFromFolder(m_dir / "heartchambers_highres", ClassMap::load("heartchambers_highres"));
        writeNiftiLabels((d / "total_ml.nii.gz").string(), total, foreign);
        writeNiftiLabels((d / "hc_ml.nii.gz").string(), hc, foreign);

        ImportOptions o;
        o.paths = {(d / "total_ml.nii.gz").string(), (d / "hc_ml.nii.gz").string()};
        o.labels = "total,heartchambers_highres";
        const ImportedSegmentation ml = importSegmentation(o);
        QVERIFY(ml.volume == importFolders({"total", "heartchambers_highres"}).volume);
        QVERIFY2(contains(sourceOf(ml, labels::kEsophagus), "label 15 of total_ml.nii.gz (esophagus)"), sourceOf(ml, labels::kEsophagus).c_str());

        // Another tool's IDs with a JSON class map of structure names.
        LabelVolume shifted = m_phantom.volume;
        Json map = Json::object();
        for (auto& v : shifted.voxels)
            if (v) v = uint8_t(v + 100);
        for (const auto& e : TissueTable::defaultTable().entries())
            if (e.id > 0) map[std::to_string(e.id + 100)] = e.name;
        std::ofstream((d / "other.json").string()) << map.dump();
        writeNiftiLabels((d / "other.nii.gz").string(), shifted, foreign);
        ImportOptions other;
        other.paths = {(d / "other.nii.gz").string()};
        other.labels = (d / "other.json").string();
        QVERIFY(importSegmentation(other).volume == m_phantom.volume);

        // A map that does not describe the file names the labels it lacks.
        ImportOptions wrong;
        wrong.paths = {(d / "total_ml.nii.gz").string()};
        wrong.labels = "heartchambers_highres";
        const std::string msg = errorOf([&] { importSegmentation(wrong); });
        QVERIFY2(contains(msg, "total_ml.nii.gz") && contains(msg, "not in the class map heartchambers_highres"), msg.c_str());
    }

    void foreignLabelMapsAreRefusedWithGuidance() {
        const fs::path d = fs::path(m_tmp.path().toStdString());
        const auto before = snapshot(d);
        // TotalSegmentator's multilabel output read as this project's map would be nonsense.
        for (const char* file : {"total_ml.nii.gz", "hc_ml.nii.gz"}) {
            ImportOptions o;
            o.paths = {(d / file).string()};
            const std::string msg = errorOf([&] { importSegmentation(o); });
            QVERIFY2(contains(msg, file) && contains(msg, "do not match this project's label table") && contains(msg, "--labels total"),
                     msg.c_str());
        }
        // This project's own map is recognised by its mark; one without the mark by its anatomy.
        writeNiftiLabels((d / "own.nii.gz").string(), m_phantom.volume);
        NiftiWriteOptions unmarked;
        unmarked.description = "";
        writeNiftiLabels((d / "own_unmarked.nii.gz").string(), m_phantom.volume, unmarked);
        for (const char* file : {"own.nii.gz", "own_unmarked.nii.gz"}) {
            ImportOptions o;
            o.paths = {(d / file).string()};
            QVERIFY(importSegmentation(o).volume == m_phantom.volume);
        }
        QVERIFY(fs::exists(d / "own.nii.gz"));
        fs::remove(d / "own.nii.gz");
        fs::remove(d / "own_unmarked.nii.gz");
        QVERIFY(snapshot(d) == before);  // refusals change nothing on disk
    }

    void otherInputsAreRefusedNamingTheFileAndTheFix() {
        auto refusal = [&](const std::vector<std::string>& paths, const std::string& labels = "", const std::string& ct = "") {
            ImportOptions o;
            o.paths = paths;
            o.labels = labels;
            o.ctPath = ct;
            return errorOf([&] { importSegmentation(o); });
        };
        const std::string ct = (m_dir / "ct.nii.gz").string();
        std::string msg = refusal({ct});
        QVERIFY2(contains(msg, ct) && contains(msg, "looks like a CT") && contains(msg, "TotalSegmentator -i"), msg.c_str());
        msg = refusal({}, "", ct);
        QVERIFY2(contains(msg, "a CT alone") && contains(msg, "--task heartchambers_highres"), msg.c_str());
        msg = refusal({(m_dir / "total").string()});
        QVERIFY2(contains(msg, "heart is one mask") && contains(msg, "heartchambers_highres"), msg.c_str());
        msg = refusal({(m_dir / "heartchambers_highres").string()});
        QVERIFY2(contains(msg, "lacks esophagus") && contains(msg, "task 'total'"), msg.c_str());
        const std::string mask = (m_dir / "heartchambers_highres/heart_atrium_left.nii.gz").string();
        msg = refusal({mask});
        QVERIFY2(contains(msg, mask) && contains(msg, "single binary mask"), msg.c_str());
        msg = refusal({(m_dir / "total").string()}, "total");
        QVERIFY2(contains(msg, "not to a mask folder"), msg.c_str());
        msg = refusal({(m_dir / "tee_extras").string()});
        QVERIFY2(contains(msg, "lacks"), msg.c_str());
        const fs::path empty = fs::path(m_tmp.path().toStdString()) / "empty_dir";
        fs::create_directories(empty);
        msg = refusal({empty.string()});
        QVERIFY2(contains(msg, "no NIfTI masks"), msg.c_str());
    }

    void brokenMasksAreNamed() {
        const fs::path base = fs::path(m_tmp.path().toStdString()) / "broken";
        auto variant = [&](const std::string& name) {
            const fs::path v = base / name;
            fs::create_directories(v);
            fs::copy(m_dir / "heartchambers_highres", v / "hc", fs::copy_options::recursive);
            return v / "hc";
        };
        auto refusal = [&](const fs::path& hc) {
            ImportOptions o;
            o.paths = {(m_dir / "total").string(), hc.string()};
            return errorOf([&] { importSegmentation(o); });
        };
        NiftiWriteOptions w;
        w.orientation = NiftiOrientation::Lps;
        w.description = "";
        // An empty mask of a chamber the trainer needs.
        fs::path hc = variant("empty");
        writeNiftiLabels((hc / "heart_atrium_left.nii.gz").string(), LabelVolume(m_phantom.volume.dims, m_phantom.volume.spacingMm, m_phantom.volume.originMm, 0), w);
        std::string msg = refusal(hc);
        QVERIFY2(contains(msg, "heart_atrium_left.nii.gz: empty mask"), msg.c_str());
        // A truncated one.
        hc = variant("truncated");
        const fs::path lv = hc / "heart_ventricle_left.nii.gz";
        fs::resize_file(lv, fs::file_size(lv) / 2);
        msg = refusal(hc);
        QVERIFY2(contains(msg, lv.string()), msg.c_str());
        // LA and LV overlapping: no priority settles which chamber those voxels are.
        hc = variant("overlap");
        LabelVolume both = readNiftiLabels((hc / "heart_ventricle_left.nii.gz").string());
        const LabelVolume la = readNiftiLabels((hc / "heart_atrium_left.nii.gz").string());
        for (size_t i = 0; i < both.voxels.size(); ++i) both.voxels[i] |= la.voxels[i];
        writeNiftiLabels((hc / "heart_ventricle_left.nii.gz").string(), both, w);
        msg = refusal(hc);
        QVERIFY2(contains(msg, "overlap") && contains(msg, "heart_atrium_left") && contains(msg, "heart_ventricle_left"), msg.c_str());
        // Masks on different grids without orientation cannot be aligned.
        const fs::path no = base / "no_orientation";
        fs::create_directories(no);
        LabelVolume a = readNiftiLabels((m_dir / "total/esophagus.nii.gz").string());
        LabelVolume b = readNiftiLabels((m_dir / "total/aorta.nii.gz").string());
        LabelVolume coarse(Vec3i(b.dims.x() / 2, b.dims.y() / 2, b.dims.z() / 2), b.spacingMm * 2.0, b.originMm, 0);
        for (int k = 0; k < coarse.dims.z(); ++k)
            for (int j = 0; j < coarse.dims.y(); ++j)
                for (int i = 0; i < coarse.dims.x(); ++i) coarse.at(i, j, k) = b.at(2 * i, 2 * j, 2 * k);
        writeNiftiLabels((no / "esophagus.nii").string(), a, w);
        writeNiftiLabels((no / "aorta.nii").string(), coarse, w);
        dropOrientation((no / "esophagus.nii").string());
        dropOrientation((no / "aorta.nii").string());
        ImportOptions o;
        o.paths = {no.string()};
        msg = errorOf([&] { importSegmentation(o); });
        QVERIFY2(contains(msg, "without orientation"), msg.c_str());
    }

    void ctIntensitiesFollowTheLabels() {
        const ImportedSegmentation s = importFolders({"total", "heartchambers_highres", "tee_extras"}, (m_dir / "ct.nii.gz").string());
        QCOMPARE(s.huVoxels.size(), s.volume.voxels.size());
        QVERIFY(s.warnings.empty() || !contains(s.warnings.back(), "CT's grid"));
        double la = 0, lung = 0;
        size_t nla = 0, nlung = 0;
        for (size_t i = 0; i < s.volume.voxels.size(); ++i) {
            if (s.volume.voxels[i] == labels::kAtriumLeft) la += s.huVoxels[i], ++nla;
            if (s.volume.voxels[i] == labels::kLungLeft) lung += s.huVoxels[i], ++nlung;
        }
        QVERIFY(std::abs(la / double(nla) - TissueTable::defaultTable()[labels::kAtriumLeft].typicalHu) < 3);
        QVERIFY(std::abs(lung / double(nlung) - TissueTable::defaultTable()[labels::kLungLeft].typicalHu) < 3);
        // A CT on another grid is resampled, with a warning; one elsewhere is refused.
        LabelVolume coarse(m_phantom.volume.dims / 2, m_phantom.volume.spacingMm * 2.0, m_phantom.volume.originMm, 0);
        const auto hu = syntheticCt(coarse, 1);
        NiftiWriteOptions w;
        w.description = "";
        const std::string other = (fs::path(m_tmp.path().toStdString()) / "ct_coarse.nii.gz").string();
        writeNiftiInt16(other, coarse, hu, w);
        const ImportedSegmentation r = importFolders({"total", "heartchambers_highres"}, other);
        bool warned = false;
        for (const auto& msg : r.warnings) warned = warned || contains(msg, "resampled onto the labels' grid");
        QVERIFY(warned);
        LabelVolume away = coarse;
        away.originMm += Vec3(0, 0, 2000);
        const std::string far = (fs::path(m_tmp.path().toStdString()) / "ct_far.nii.gz").string();
        writeNiftiInt16(far, away, hu, w);
        const std::string msg = errorOf([&] { importFolders({"total", "heartchambers_highres"}, far); });
        QVERIFY2(contains(msg, "not the scan they were segmented from"), msg.c_str());
    }

    void aCtAsADicomSeriesReadsAsItsNiftiDoes() {
        // The synthetic CT as a scanner writes it: axial LPS slices, one per file, files in no
        // particular order, stored values offset by the rescale intercept.
        const LabelVolume& v = m_phantom.volume;
        const std::vector<int16_t> hu = syntheticCt(v, 5);
        testing::DicomSeries d;
        d.columns = v.dims.x();
        d.rows = v.dims.y();
        d.slices = v.dims.z();
        d.columnSpacingMm = v.spacingMm.x();
        d.rowSpacingMm = v.spacingMm.y();
        d.sliceSpacingMm = v.spacingMm.z();
        const Vec3 far = v.worldMax();
        d.position[0] = -far.x();  // LPS of the first pixel: the patient's right, anterior corner
        d.position[1] = -far.y();
        d.position[2] = v.originMm.z();
        d.intercept = -1024;
        d.stored = [&](int c, int r, int s) { return int16_t(hu[v.index(v.dims.x() - 1 - c, v.dims.y() - 1 - r, s)] + 1024); };
        std::vector<int> order(size_t(d.slices));
        for (int s = 0; s < d.slices; ++s) order[size_t(s)] = (s * 37) % d.slices;
        std::sort(order.begin(), order.end());
        order.erase(std::unique(order.begin(), order.end()), order.end());
        QCOMPARE(int(order.size()), d.slices);
        std::rotate(order.begin(), order.begin() + d.slices / 3, order.end());
        const fs::path dcm = fs::path(m_tmp.path().toStdString()) / "dicom";
        fs::create_directories(dcm);
        testing::writeDicomSeries(dcm.string(), d, order);
        std::ofstream((dcm / "README.txt").string()) << "not a DICOM file";

        const ImportedSegmentation a = importFolders({"total", "heartchambers_highres"}, (m_dir / "ct.nii.gz").string());
        const ImportedSegmentation b = importFolders({"total", "heartchambers_highres"}, dcm.string());
        QVERIFY(a.huVoxels == b.huVoxels);
        for (const auto& w : b.warnings) QVERIFY2(!contains(w, "CT's grid"), w.c_str());

        // A missing slice, a lone slice, no slices.
        fs::remove(dcm / "slice_010.dcm");
        std::string msg = errorOf([&] { importFolders({"total", "heartchambers_highres"}, dcm.string()); });
        QVERIFY2(contains(msg, "not evenly spaced"), msg.c_str());
        const fs::path one = fs::path(m_tmp.path().toStdString()) / "dicom_one";
        fs::create_directories(one);
        fs::copy_file(dcm / "slice_000.dcm", one / "slice_000.dcm");
        msg = errorOf([&] { importFolders({"total", "heartchambers_highres"}, one.string()); });
        QVERIFY2(contains(msg, "one DICOM slice is not a CT volume"), msg.c_str());
        fs::remove(one / "slice_000.dcm");
        msg = errorOf([&] { importFolders({"total", "heartchambers_highres"}, one.string()); });
        QVERIFY2(contains(msg, "no DICOM image"), msg.c_str());
    }

    void classMapsAreValidated() {
        QCOMPARE(ClassMap::load("total").classes.at(51), std::string("heart"));
        QCOMPARE(ClassMap::load("total").classes.at(2), std::string("kidney_right"));
        QCOMPARE(ClassMap::load("heartchambers_highres").classes.at(7), std::string("pulmonary_artery"));
        QCOMPARE(ClassMap::parse(R"({"1": "heart", "2": "aorta"})", "m").classes.size(), size_t(2));
        for (const auto& [text, expected] : std::vector<std::pair<std::string, std::string>>{
                 {"[1, 2]", "JSON object"},
                 {R"({"x": "heart"})", "not an integer"},
                 {R"({"0": "heart"})", "not an integer in 1..65535"},
                 {R"({"1": 5})", "must name a structure"},
                 {R"({"1": "aorta", "2": "aorta"})", "two class ids"},
                 {"{}", "names no classes"},
                 {R"({"format": "other"})", "tee-class-map"},
                 {"{", "parse error"}}) {
            const std::string msg = errorOf([&] { ClassMap::parse(text, "map.json"); });
            QVERIFY2(contains(msg, "map.json") && contains(msg, expected), (text + " -> " + msg).c_str());
        }
        QVERIFY(contains(errorOf([] { ClassMap::load("/nonexistent/map.json"); }), "no such class map"));
    }
};

QTEST_APPLESS_MAIN(TestSegmentationImport)
#include "test_segmentation_import.moc"
