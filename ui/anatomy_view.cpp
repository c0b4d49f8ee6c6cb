#include "ui/anatomy_view.h"

#include "anatomy/tissue_table.h"
#include "ui/x_display.h"

#include <QElapsedTimer>
#include <QMouseEvent>
#include <QPainter>
#include <QToolButton>
#include <QWheelEvent>
#include <QtConcurrent/QtConcurrent>

#include <vtkActor.h>
#include <vtkAppendPolyData.h>
#include <vtkAutoInit.h>
#include <vtkCamera.h>
#include <vtkCellArray.h>
#include <vtkConeSource.h>
#include <vtkPoints.h>
#include <vtkPolyData.h>
#include <vtkPolyDataMapper.h>
#include <vtkPolyDataNormals.h>
#include <vtkProperty.h>
#include <vtkQuadricDecimation.h>
#include <vtkRenderWindow.h>
#include <vtkRenderer.h>
#include <vtkSmartPointer.h>
#include <vtkSphereSource.h>
#include <vtkTubeFilter.h>
#include <vtkUnsignedCharArray.h>

#include <cmath>

VTK_MODULE_INIT(vtkRenderingOpenGL2);

namespace teesim::ui {

namespace {

using anatomy::labels::kAorta;
using anatomy::labels::kAtrialAppendageLeft;
using anatomy::labels::kAtriumLeft;
using anatomy::labels::kAtriumRight;
using anatomy::labels::kEsophagus;
using anatomy::labels::kHeartWall;
using anatomy::labels::kInferiorVenaCava;
using anatomy::labels::kMyocardium;
using anatomy::labels::kPulmonaryArtery;
using anatomy::labels::kSuperiorVenaCava;
using anatomy::labels::kValveAortic;
using anatomy::labels::kValveMitral;
using anatomy::labels::kValveTricuspid;
using anatomy::labels::kVentricleLeft;
using anatomy::labels::kVentricleRight;

// How each displayed structure is drawn. Lungs, spine and soft tissue are left out: they
// would hide the heart and cost most of the triangles. Budgets keep the whole scene near 25k
// triangles, interactive on a software renderer (docs/ARCHITECTURE.md §5).
struct Style {
    uint8_t label;
    double opacity;
    int triangleBudget;
};
constexpr Style kStyles[] = {
    {kAtriumLeft, 0.40, 2000},      {kAtriumRight, 0.40, 2000},    {kVentricleLeft, 0.40, 2000},
    {kVentricleRight, 0.40, 2000},  {kAtrialAppendageLeft, 0.45, 1200},
    {kMyocardium, 0.16, 2500},      {kHeartWall, 0.13, 2500},
    {kAorta, 0.38, 2000},           {kPulmonaryArtery, 0.38, 2000}, {kSuperiorVenaCava, 0.38, 1200},
    {kInferiorVenaCava, 0.38, 1200},
    {kValveMitral, 0.9, 1200},      {kValveTricuspid, 0.9, 1200},  {kValveAortic, 0.9, 1200},
    {kEsophagus, 0.22, 1500},
};
const Style* styleOf(uint8_t label) {
    for (const Style& s : kStyles)
        if (s.label == label) return &s;
    return nullptr;
}

constexpr double kBackground[3] = {0.09, 0.10, 0.13};
constexpr double kLiveColour[3] = {0.86, 0.88, 0.92};   // the probe in hand: steel
constexpr double kLiveSector[3] = {0.55, 0.85, 1.00};
constexpr double kGoalColour[3] = {0.10, 0.90, 0.30};   // the goal pose: green
constexpr double kArrowColour[3] = {1.00, 0.50, 0.05};  // guidance: orange

// Negative / positive direction of each DOF in sonographer's words (as in GuidanceView).
const char* kWords[5][2] = {{"withdraw", "advance"},
                            {"counter-clockwise", "clockwise"},
                            {"omniplane −", "omniplane +"},
                            {"retroflex", "anteflex"},
                            {"flex left", "flex right"}};

vtkSmartPointer<vtkPolyData> polyFromMesh(const anatomy::TriangleMesh& m) {
    auto points = vtkSmartPointer<vtkPoints>::New();
    points->SetDataTypeToFloat();
    points->SetNumberOfPoints(vtkIdType(m.verticesMm.size()));
    for (size_t i = 0; i < m.verticesMm.size(); ++i)
        points->SetPoint(vtkIdType(i), m.verticesMm[i].x(), m.verticesMm[i].y(), m.verticesMm[i].z());
    auto cells = vtkSmartPointer<vtkCellArray>::New();
    cells->AllocateExact(vtkIdType(m.triangles.size()), vtkIdType(3 * m.triangles.size()));
    for (const auto& t : m.triangles) {
        const vtkIdType ids[3] = {t[0], t[1], t[2]};
        cells->InsertNextCell(3, ids);
    }
    auto poly = vtkSmartPointer<vtkPolyData>::New();
    poly->SetPoints(points);
    poly->SetPolys(cells);
    return poly;
}

// Decimated (when over budget) and smooth-shaded copy of a structure's surface.
vtkSmartPointer<vtkPolyData> displayMesh(const anatomy::TriangleMesh& m, int budget) {
    vtkSmartPointer<vtkPolyData> poly = polyFromMesh(m);
    const auto n = vtkIdType(m.triangles.size());
    if (n > budget) {
        auto dec = vtkSmartPointer<vtkQuadricDecimation>::New();
        dec->SetInputData(poly);
        dec->SetTargetReduction(1.0 - double(budget) / double(n));
        dec->VolumePreservationOn();
        dec->Update();
        poly = dec->GetOutput();
    }
    auto normals = vtkSmartPointer<vtkPolyDataNormals>::New();
    normals->SetInputData(poly);
    normals->SplittingOff();
    normals->ConsistencyOff();
    normals->AutoOrientNormalsOff();
    normals->Update();
    return normals->GetOutput();
}

vtkSmartPointer<vtkPolyData> polyline(const std::vector<Vec3>& pts) {
    auto points = vtkSmartPointer<vtkPoints>::New();
    auto lines = vtkSmartPointer<vtkCellArray>::New();
    lines->InsertNextCell(vtkIdType(pts.size()));
    for (size_t i = 0; i < pts.size(); ++i) {
        points->InsertNextPoint(pts[i].x(), pts[i].y(), pts[i].z());
        lines->InsertCellPoint(vtkIdType(i));
    }
    auto poly = vtkSmartPointer<vtkPolyData>::New();
    poly->SetPoints(points);
    poly->SetLines(lines);
    return poly;
}

vtkSmartPointer<vtkPolyData> tube(const std::vector<Vec3>& pts, double radiusMm, int sides = 12) {
    // Tubes need distinct consecutive points.
    std::vector<Vec3> clean;
    for (const Vec3& p : pts)
        if (clean.empty() || (p - clean.back()).norm() > 1e-3) clean.push_back(p);
    if (clean.size() < 2) return vtkSmartPointer<vtkPolyData>::New();
    auto f = vtkSmartPointer<vtkTubeFilter>::New();
    f->SetInputData(polyline(clean));
    f->SetRadius(radiusMm);
    f->SetNumberOfSides(sides);
    f->CappingOn();
    f->Update();
    return f->GetOutput();
}

vtkSmartPointer<vtkActor> makeActor(const double rgb[3], double opacity) {
    auto actor = vtkSmartPointer<vtkActor>::New();
    actor->SetMapper(vtkSmartPointer<vtkPolyDataMapper>::New());
    vtkProperty* p = actor->GetProperty();
    p->SetColor(rgb[0], rgb[1], rgb[2]);
    p->SetOpacity(opacity);
    p->SetAmbient(0.25);
    p->SetDiffuse(0.75);
    p->SetSpecular(0.15);
    return actor;
}

void setPoly(vtkActor* actor, vtkPolyData* poly) {
    vtkPolyDataMapper::SafeDownCast(actor->GetMapper())->SetInputData(poly);
}

} // namespace

// The probe drawn at one pose: shaft, transducer head, face marker, sector fan and outline.
struct ProbeActors {
    vtkSmartPointer<vtkActor> shaft, head, face, fan, outline;
    void create(const double colour[3], const double sector[3]) {
        shaft = makeActor(colour, 1.0);
        head = makeActor(colour, 1.0);
        const double dark[3] = {colour[0] * 0.35, colour[1] * 0.35, colour[2] * 0.35};
        face = makeActor(dark, 1.0);
        fan = makeActor(sector, 0.28);
        fan->GetProperty()->LightingOff();
        outline = makeActor(sector, 1.0);
        outline->GetProperty()->SetLineWidth(2.0);
        outline->GetProperty()->LightingOff();
    }
    std::array<vtkActor*, 5> all() const { return {shaft, head, face, fan, outline}; }
    void setVisible(bool on) {
        for (vtkActor* a : all()) a->SetVisibility(on);
    }
    void update(const probe::ProbePose& pose, const usim::SectorConfig& sector) {
        setPoly(shaft, tube(pose.shaftMm, 5.0));
        const Vec3 tipEnd = pose.worldFromTip.translation();
        const Vec3 tTip = pose.worldFromTip.linear().col(2);
        setPoly(head, tube({tipEnd - 16.0 * tTip, tipEnd}, 6.5, 16));
        auto sphere = vtkSmartPointer<vtkSphereSource>::New();
        const Vec3 o = pose.plane.originMm;
        sphere->SetCenter(o.x(), o.y(), o.z());
        sphere->SetRadius(3.0);
        sphere->Update();
        setPoly(face, sphere->GetOutput());

        // The sector: apex at the transducer, an arc at the imaging depth.
        const int n = 32;
        const double half = degToRad(sector.sectorAngleDeg / 2);
        auto points = vtkSmartPointer<vtkPoints>::New();
        points->InsertNextPoint(o.x(), o.y(), o.z());
        for (int i = 0; i <= n; ++i) {
            const double th = -half + 2 * half * i / n;
            const Vec3 p = pose.plane.worldOf(sector.depthMm * std::sin(th), sector.depthMm * std::cos(th));
            points->InsertNextPoint(p.x(), p.y(), p.z());
        }
        auto polys = vtkSmartPointer<vtkCellArray>::New();
        for (int i = 0; i < n; ++i) {
            const vtkIdType tri[3] = {0, i + 1, i + 2};
            polys->InsertNextCell(3, tri);
        }
        auto fanPoly = vtkSmartPointer<vtkPolyData>::New();
        fanPoly->SetPoints(points);
        fanPoly->SetPolys(polys);
        setPoly(fan, fanPoly);
        auto lines = vtkSmartPointer<vtkCellArray>::New();
        lines->InsertNextCell(n + 3);
        for (int i = 0; i <= n + 1; ++i) lines->InsertCellPoint(i);
        lines->InsertCellPoint(0);
        auto outlinePoly = vtkSmartPointer<vtkPolyData>::New();
        outlinePoly->SetPoints(points);
        outlinePoly->SetLines(lines);
        setPoly(outline, outlinePoly);
    }
};

struct AnatomyView::Prepared {
    int generation = 0;
    std::vector<std::pair<uint8_t, vtkSmartPointer<vtkPolyData>>> meshes;
    int triangles = 0;
    std::array<double, 6> heartBounds{0, 0, 0, 0, 0, 0};
};

struct AnatomyView::Impl {
    vtkSmartPointer<vtkRenderWindow> window;
    vtkSmartPointer<vtkRenderer> renderer;
    std::vector<vtkSmartPointer<vtkActor>> anatomy;
    ProbeActors live, goal;
    std::vector<vtkSmartPointer<vtkActor>> arrows;
    std::vector<std::pair<Vec3, QString>> arrowLabels;      // world anchor, text
    std::vector<std::pair<QPointF, QString>> labelsOnScreen; // after the last render
    vtkSmartPointer<vtkUnsignedCharArray> pixels = vtkSmartPointer<vtkUnsignedCharArray>::New();
    int triangles = 0;
    std::array<double, 6> heartBounds{0, 0, 0, 0, 0, 0};
    bool haveBounds = false;
};

AnatomyView::AnatomyView(QWidget* parent) : QWidget(parent), d(std::make_unique<Impl>()) {
    setObjectName("anatomy_view");
    setMinimumSize(minimumSizeHint());
    setFocusPolicy(Qt::NoFocus);
    setAttribute(Qt::WA_OpaquePaintEvent);
    m_prepareWatcher = std::make_unique<QFutureWatcher<std::shared_ptr<Prepared>>>();
    connect(m_prepareWatcher.get(), &QFutureWatcher<std::shared_ptr<Prepared>>::finished, this,
            &AnatomyView::onMeshesPrepared);
    // Coalesces the changes of one event-loop pass (mouse moves, probe + guidance) into one render.
    m_renderTimer.setSingleShot(true);
    m_renderTimer.setInterval(0);
    connect(&m_renderTimer, &QTimer::timeout, this, [this] {
        if (isVisible()) renderNow();
    });
    m_resetButton = new QToolButton(this);
    m_resetButton->setObjectName("reset_camera");
    m_resetButton->setText(QStringLiteral("Reset camera"));
    m_resetButton->setFocusPolicy(Qt::NoFocus);
    connect(m_resetButton, &QToolButton::clicked, this, &AnatomyView::resetCamera);

    // VTK's X render window aborts the process without a display; check first.
    std::string why;
    m_available = xDisplayAvailable(&why);
    m_unavailableReason = QString::fromStdString(why);
    if (!m_available) return;
    d->renderer = vtkSmartPointer<vtkRenderer>::New();
    d->renderer->SetBackground(kBackground[0], kBackground[1], kBackground[2]);
    d->window = vtkSmartPointer<vtkRenderWindow>::New();
    d->window->SetOffScreenRendering(1);
    d->window->SetMultiSamples(0);
    d->window->AddRenderer(d->renderer);
    d->live.create(kLiveColour, kLiveSector);
    d->goal.create(kGoalColour, kGoalColour);
    for (auto* probe : {&d->live, &d->goal}) {
        for (vtkActor* a : probe->all()) d->renderer->AddActor(a);
        probe->setVisible(false);
    }
}

AnatomyView::~AnatomyView() {
    m_prepareWatcher->waitForFinished();
    if (d->window) d->window->Finalize();
}

void AnatomyView::setPatient(env::PatientContextPtr ctx) {
    m_ctx = std::move(ctx);
    m_anatomyReady = false;
    m_cameraSet = false;
    ++m_prepareGeneration;
    if (!m_available) return;
    for (auto& a : d->anatomy) d->renderer->RemoveActor(a);
    d->anatomy.clear();
    d->triangles = 0;
    d->haveBounds = false;
    if (!m_ctx) {
        m_probe.reset();
        m_goal.reset();
        m_action.reset();
        rebuildProbe();
        rebuildGoal();
        rebuildGuidance();
        scheduleRender();
        return;
    }
    rebuildProbe();
    rebuildGoal();
    rebuildGuidance();
    // Decimation takes a few hundred ms for a whole patient: a worker thread does it.
    const int generation = m_prepareGeneration;
    anatomy::PatientPtr patient = m_ctx->patient;
    m_prepareWatcher->waitForFinished();
    m_prepareWatcher->setFuture(QtConcurrent::run([patient, generation] {
        auto out = std::make_shared<Prepared>();
        out->generation = generation;
        Eigen::AlignedBox3d heart;
        for (const auto& m : patient->meshes()) {
            const Style* style = styleOf(m.label);
            if (!style || m.triangles.empty()) continue;
            auto poly = displayMesh(m, style->triangleBudget);
            out->triangles += int(poly->GetNumberOfPolys());
            if (m.label != kEsophagus && m.label != kSuperiorVenaCava && m.label != kInferiorVenaCava &&
                m.label != kAorta)  // the aorta's arch and descending part are far from the heart
                for (const auto& v : m.verticesMm) heart.extend(v.cast<double>());
            out->meshes.emplace_back(m.label, poly);
        }
        if (!heart.isEmpty())
            out->heartBounds = {heart.min().x(), heart.max().x(), heart.min().y(), heart.max().y(),
                                heart.min().z(), heart.max().z()};
        return out;
    }));
    scheduleRender();
}

void AnatomyView::onMeshesPrepared() {
    const std::shared_ptr<Prepared> p = m_prepareWatcher->result();
    if (!p || p->generation != m_prepareGeneration || !m_available) return;
    const auto& table = anatomy::TissueTable::defaultTable();
    for (const auto& [label, poly] : p->meshes) {
        const Style* style = styleOf(label);
        const auto c = table[label].colour;
        const double rgb[3] = {c[0] / 255.0, c[1] / 255.0, c[2] / 255.0};
        auto actor = makeActor(rgb, style->opacity);
        actor->GetProperty()->SetSpecular(0.25);
        setPoly(actor, poly);
        d->renderer->AddActor(actor);
        d->anatomy.push_back(actor);
    }
    d->triangles = p->triangles;
    d->heartBounds = p->heartBounds;
    d->haveBounds = p->heartBounds[1] > p->heartBounds[0];
    m_anatomyReady = true;
    if (!m_cameraSet) resetCamera();
    scheduleRender();
}

void AnatomyView::setProbe(const probe::ProbeState& s) {
    m_probe = s;
    rebuildProbe();
    rebuildGuidance();  // the arrows sit on the probe
    scheduleRender();
}

void AnatomyView::setGoal(const std::optional<probe::ProbeState>& goal) {
    m_goal = goal;
    rebuildGoal();
    scheduleRender();
}

void AnatomyView::setGuidance(const std::optional<probe::DofVector>& action) {
    if (action == m_action) return;
    m_action = action;
    rebuildGuidance();
    scheduleRender();
}

void AnatomyView::rebuildProbe() {
    if (!m_available) return;
    if (!m_ctx || !m_probe) {
        d->live.setVisible(false);
        return;
    }
    d->live.update(m_ctx->kinematics->forward(*m_probe), m_ctx->simulator->config().sector);
    d->live.setVisible(true);
}

void AnatomyView::rebuildGoal() {
    if (!m_available) return;
    if (!m_ctx || !m_goal) {
        d->goal.setVisible(false);
        return;
    }
    d->goal.update(m_ctx->kinematics->forward(*m_goal), m_ctx->simulator->config().sector);
    d->goal.setVisible(true);
}

void AnatomyView::rebuildGuidance() {
    if (!m_available) return;
    for (auto& a : d->arrows) d->renderer->RemoveActor(a);
    d->arrows.clear();
    d->arrowLabels.clear();
    if (!m_ctx || !m_probe || !m_action) return;
    // Each arrow is the path a point on the probe (or, for the omniplane, on the sector) takes
    // when the DOF moves in the suggested direction, traced through the kinematics: advance
    // runs along the shaft, rotation curves around it, the omniplane sweeps the sector, flexion
    // bends the tip. Full strength sweeps the ranges below.
    constexpr double kSweep[5] = {25.0, 45.0, 40.0, 30.0, 30.0};  // mm or degrees at |a| = 1
    const auto& kin = *m_ctx->kinematics;
    const double depth = 0.4 * m_ctx->simulator->config().sector.depthMm;
    auto anchor = [depth](int dof, const probe::ProbePose& pose) -> Vec3 {
        const Isometry3& tip = pose.worldFromTip;
        switch (dof) {
        case 0: return tip * Vec3(11.0, 0.0, -8.0);           // beside the head, on the left
        case 1: return tip * Vec3(0.0, -12.0, -10.0);         // behind the head
        case 2: return pose.plane.worldOf(depth * std::sin(0.6), depth * std::cos(0.6));  // on the sector
        default: return tip * Vec3(0.0, 0.0, 12.0);           // beyond the tip end
        }
    };
    const auto base = m_probe->toArray();
    for (int dof = 0; dof < 5; ++dof) {
        const double a = std::clamp((*m_action)[size_t(dof)], -1.0, 1.0);
        if (std::abs(a) < 0.1) continue;
        std::vector<Vec3> path;
        constexpr int kSamples = 12;
        for (int i = 0; i <= kSamples; ++i) {
            auto s = base;
            s[size_t(dof)] += a * kSweep[dof] * i / kSamples;
            path.push_back(anchor(dof, kin.forward(probe::ProbeState::fromArray(s))));
        }
        double length = 0;
        for (size_t i = 1; i < path.size(); ++i) length += (path[i] - path[i - 1]).norm();
        if (length < 2.0) continue;  // at a limit: nothing to show
        const Vec3 end = path.back();
        Vec3 dir = end - path[path.size() - 2];
        if (dir.norm() < 1e-6) continue;
        dir.normalize();
        const double radius = 0.9 + 0.8 * std::abs(a);
        auto cone = vtkSmartPointer<vtkConeSource>::New();
        const double h = 3.5 * radius + 2.0;
        const Vec3 c = end + 0.5 * h * dir;
        cone->SetCenter(c.x(), c.y(), c.z());
        cone->SetDirection(dir.x(), dir.y(), dir.z());
        cone->SetHeight(h);
        cone->SetRadius(2.2 * radius);
        cone->SetResolution(16);
        cone->Update();
        auto append = vtkSmartPointer<vtkAppendPolyData>::New();
        append->AddInputData(tube(path, radius, 10));
        append->AddInputData(cone->GetOutput());
        append->Update();
        auto actor = makeActor(kArrowColour, 1.0);
        setPoly(actor, append->GetOutput());
        d->renderer->AddActor(actor);
        d->arrows.push_back(actor);
        d->arrowLabels.emplace_back(end + (h + 2.0) * dir, QString::fromUtf8(kWords[dof][a > 0 ? 1 : 0]));
    }
}

void AnatomyView::resetCamera() {
    if (!m_available) return;
    vtkCamera* cam = d->renderer->GetActiveCamera();
    Vec3 centre(0, 0, 0);
    double radius = 80;
    if (d->haveBounds) {
        const auto& b = d->heartBounds;
        centre = Vec3((b[0] + b[1]) / 2, (b[2] + b[3]) / 2, (b[4] + b[5]) / 2);
        radius = 0.5 * Vec3(b[1] - b[0], b[3] - b[2], b[5] - b[4]).norm();
    } else if (m_ctx && m_probe) {
        centre = m_ctx->kinematics->forward(*m_probe).plane.originMm;
    }
    // A left anterior oblique view from slightly above: the heart in front, the probe in the
    // oesophagus behind it seen through the translucent atria. Patient RAS: -x is the left.
    const Vec3 dir = Vec3(-0.85, 0.40, 0.35).normalized();
    const double viewAngle = 30.0;
    // Fit the heart in the narrower of the two view angles.
    const double aspect = height() > 0 ? std::clamp(double(width()) / height(), 0.3, 3.0) : 1.0;
    const double narrowHalf = std::min(degToRad(viewAngle / 2), std::atan(std::tan(degToRad(viewAngle / 2)) * aspect));
    const double dist = 0.75 * radius / std::sin(narrowHalf);  // the bounding sphere is generous
    cam->SetViewAngle(viewAngle);
    cam->SetFocalPoint(centre.x(), centre.y(), centre.z());
    const Vec3 pos = centre + dist * dir;
    cam->SetPosition(pos.x(), pos.y(), pos.z());
    cam->SetViewUp(0, 0, 1);
    cam->OrthogonalizeViewUp();
    d->renderer->ResetCameraClippingRange();
    m_cameraSet = d->haveBounds;
    scheduleRender();
}

void AnatomyView::orbitCamera(double azimuthDeg, double elevationDeg) {
    if (!m_available) return;
    vtkCamera* cam = d->renderer->GetActiveCamera();
    cam->Azimuth(azimuthDeg);
    cam->Elevation(elevationDeg);
    cam->OrthogonalizeViewUp();
    scheduleRender();
}

bool AnatomyView::goalProbeVisible() const { return m_available && d->goal.shaft->GetVisibility(); }
int AnatomyView::guidanceArrowCount() const { return int(d->arrows.size()); }
int AnatomyView::displayTriangles() const { return d->triangles; }

void AnatomyView::scheduleRender() {
    if (!m_available) {
        update();
        return;
    }
    if (!m_renderTimer.isActive()) m_renderTimer.start();
}

void AnatomyView::renderNow() {
    m_renderTimer.stop();
    if (!m_available) return;
    const int w = std::max(1, width()), h = std::max(1, height());
    QElapsedTimer clock;
    clock.start();
    d->renderer->ResetCameraClippingRange();
    d->window->SetSize(w, h);
    d->window->Render();
    d->window->GetPixelData(0, 0, w - 1, h - 1, 0, d->pixels, 0);
    // VTK's rows run bottom-up.
    m_image = QImage(d->pixels->GetPointer(0), w, h, 3 * w, QImage::Format_RGB888).mirrored();
    d->labelsOnScreen.clear();
    for (const auto& [world, text] : d->arrowLabels) {
        d->renderer->SetWorldPoint(world.x(), world.y(), world.z(), 1.0);
        d->renderer->WorldToDisplay();
        double p[3];
        d->renderer->GetDisplayPoint(p);
        d->labelsOnScreen.emplace_back(QPointF(p[0], h - p[1]), text);
    }
    m_lastRenderMs = double(clock.nsecsElapsed()) / 1e6;
    ++m_renders;
    update();
    Q_EMIT rendered();
}

void AnatomyView::paintEvent(QPaintEvent*) {
    QPainter p(this);
    p.fillRect(rect(), QColor::fromRgbF(float(kBackground[0]), float(kBackground[1]), float(kBackground[2])));
    p.setPen(QColor(220, 220, 220));
    if (!m_available) {
        p.drawText(rect().adjusted(10, 10, -10, -10), Qt::AlignCenter | Qt::TextWordWrap,
                   QStringLiteral("The 3D view needs an X display (%1).").arg(m_unavailableReason));
        return;
    }
    // The widget paints opaquely: before the first render its background, not what was there.
    if (!m_image.isNull()) p.drawImage(QPoint(0, 0), m_image);
    else p.fillRect(rect(), QColor::fromRgbF(float(kBackground[0]), float(kBackground[1]), float(kBackground[2])));
    p.setRenderHint(QPainter::Antialiasing);
    QFont bold = font();
    bold.setBold(true);
    p.setFont(bold);
    std::vector<QRectF> placed;
    const QFontMetrics metrics(bold);
    for (const auto& [pos, text] : d->labelsOnScreen) {
        const double w = metrics.horizontalAdvance(text) + 6;
        QRectF box(pos.x() - w / 2, pos.y() - 9, w, 18);
        // Arrows near the tip end close together: stack their labels instead of overlapping.
        for (int tries = 0; tries < 6; ++tries) {
            const bool clash = std::any_of(placed.begin(), placed.end(), [&](const QRectF& r) { return r.intersects(box); });
            if (!clash) break;
            box.translate(0, 17);
        }
        placed.push_back(box);
        p.setPen(QColor(0, 0, 0, 200));
        p.drawText(box.translated(1, 1), Qt::AlignCenter, text);
        p.setPen(QColor::fromRgbF(float(kArrowColour[0]), float(kArrowColour[1]), float(kArrowColour[2])));
        p.drawText(box, Qt::AlignCenter, text);
    }
    p.setFont(font());
    p.setPen(QColor(220, 220, 220));
    // Legend and mouse hints.
    auto swatch = [&](int y, const double c[3], const QString& text) {
        p.fillRect(QRect(8, y + 3, 12, 10), QColor::fromRgbF(float(c[0]), float(c[1]), float(c[2])));
        p.setPen(QColor(220, 220, 220));
        p.drawText(QRect(26, y, 200, 16), Qt::AlignLeft | Qt::AlignVCenter, text);
    };
    p.drawText(QRect(8, 4, width() - 120, 18), Qt::AlignLeft | Qt::AlignVCenter, QStringLiteral("3D anatomy"));
    swatch(24, kLiveColour, QStringLiteral("probe and sector now"));
    if (m_goal) swatch(42, kGoalColour, QStringLiteral("goal pose"));
    if (!d->arrows.empty()) swatch(m_goal ? 60 : 42, kArrowColour, QStringLiteral("guidance"));
    p.setPen(QColor(160, 160, 170));
    p.drawText(QRect(8, height() - 22, width() - 16, 18), Qt::AlignLeft | Qt::AlignVCenter,
               QStringLiteral("drag: rotate · wheel: zoom · right drag: pan"));
    if (m_ctx && !m_anatomyReady)
        p.drawText(rect(), Qt::AlignCenter, QStringLiteral("Preparing the 3D anatomy…"));
}

void AnatomyView::resizeEvent(QResizeEvent*) {
    m_resetButton->adjustSize();
    m_resetButton->move(width() - m_resetButton->width() - 6, 6);
    scheduleRender();
}

void AnatomyView::showEvent(QShowEvent*) { scheduleRender(); }

void AnatomyView::mousePressEvent(QMouseEvent* e) {
    m_dragButton = e->button();
    m_lastMouse = e->position().toPoint();
}

void AnatomyView::mouseReleaseEvent(QMouseEvent*) { m_dragButton = Qt::NoButton; }

void AnatomyView::mouseMoveEvent(QMouseEvent* e) {
    if (!m_available || m_dragButton == Qt::NoButton) return;
    const QPoint pos = e->position().toPoint();
    const QPoint delta = pos - m_lastMouse;
    m_lastMouse = pos;
    vtkCamera* cam = d->renderer->GetActiveCamera();
    if (m_dragButton == Qt::LeftButton) {
        orbitCamera(-0.4 * delta.x(), 0.4 * delta.y());
        return;
    }
    // Pan: move the camera and its focal point in the view plane, one pixel per pixel.
    Vec3 pos3, focal, up;
    cam->GetPosition(pos3.data());
    cam->GetFocalPoint(focal.data());
    cam->GetViewUp(up.data());
    const Vec3 forward = (focal - pos3).normalized();
    const Vec3 right = forward.cross(up).normalized();
    const double mmPerPixel = 2.0 * (focal - pos3).norm() * std::tan(degToRad(cam->GetViewAngle() / 2)) / std::max(1, height());
    const Vec3 shift = (-delta.x() * right + delta.y() * up.normalized()) * mmPerPixel;
    const Vec3 f2 = focal + shift, p2 = pos3 + shift;
    cam->SetFocalPoint(f2.data());
    cam->SetPosition(p2.data());
    scheduleRender();
}

void AnatomyView::wheelEvent(QWheelEvent* e) {
    if (!m_available) return;
    const double steps = e->angleDelta().y() / 120.0;
    d->renderer->GetActiveCamera()->Dolly(std::pow(1.15, steps));
    scheduleRender();
}

} // namespace teesim::ui
