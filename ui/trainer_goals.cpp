// The trainer's goals of one's own: "Save as goal" (a bookmark of the current pose and image on
// this patient) and "Goal image from file…" (an image-only goal), stored in the goals file
// beside the session data and listed in the goal menu.

#include "ui/trainer_window.h"

#include "ui/anatomy_view.h"
#include "ui/image_convert.h"
#include "ui/sector_view.h"

#include "common/error.h"
#include "progress/progress_db.h"

#include <QComboBox>
#include <QDateTime>
#include <QFileDialog>
#include <QFileInfo>
#include <QInputDialog>
#include <QLabel>
#include <QMenu>
#include <QToolButton>
#include <QPushButton>
#include <QStandardItemModel>
#include <QStatusBar>

namespace teesim::ui {

namespace {
constexpr const char* kSavedGoalsHeading = "— Saved goals —";
} // namespace

QToolButton* TrainerWindow::buildCustomGoalButton(QWidget* parent) {
    auto* button = new QToolButton(parent);
    button->setObjectName("custom_goals");
    button->setText(QStringLiteral("+"));
    button->setToolTip(QStringLiteral("Goals of your own: save the current view as a goal, or take a goal image from a file"));
    button->setPopupMode(QToolButton::InstantPopup);
    button->setFocusPolicy(Qt::NoFocus);
    auto* menu = new QMenu(button);
    QAction* save = menu->addAction(QStringLiteral("Save as goal…"));
    save->setObjectName("save_goal");
    save->setToolTip(QStringLiteral("Store the current image and probe pose as a named goal for this patient: "
                                    "the guidance brings the probe back to it"));
    QAction* fromFile = menu->addAction(QStringLiteral("Goal image from file…"));
    fromFile->setObjectName("goal_from_file");
    fromFile->setToolTip(QStringLiteral("Any image as the goal (another patient's frame, a screenshot from a real machine): "
                                        "no ground-truth pose, so the errors are hidden"));
    menu->setToolTipsVisible(true);
    button->setMenu(menu);
    connect(save, &QAction::triggered, this, [this] {
        if (!m_c.patient()) return;
        bool ok = false;
        const QString suggested = QStringLiteral("%1 %2").arg(QString::fromStdString(m_c.patientId()),
                                                            QDateTime::currentDateTime().toString(QStringLiteral("yyyy-MM-dd HH:mm")));
        const QString name = QInputDialog::getText(this, QStringLiteral("Save as goal"), QStringLiteral("Name of the goal:"),
                                                   QLineEdit::Normal, suggested, &ok);
        if (!ok) return;
        QString error;
        if (!saveCurrentAsGoal(name.trimmed(), &error)) showError(QStringLiteral("Cannot save the goal"), error);
    });
    connect(fromFile, &QAction::triggered, this, [this] {
        const QString path = QFileDialog::getOpenFileName(this, QStringLiteral("Goal image"), QString(),
                                                          QStringLiteral("Images (*.png *.jpg *.jpeg *.bmp *.tif *.tiff *.pgm);;All files (*)"));
        if (path.isEmpty()) return;
        QString error;
        if (!openGoalImage(path, &error)) showError(QStringLiteral("Cannot use this goal image"), error);
    });
    loadCustomGoalsFile();
    return button;
}

void TrainerWindow::loadCustomGoalsFile() {
    const std::string path = progress::defaultGoalsPath();
    try {
        m_customGoals = curriculum::loadCustomGoals(path);
        m_customGoalsError.clear();
    } catch (const std::exception& e) {
        // Kept as it is on disk: saving is refused until the file is mended or moved.
        m_customGoals = curriculum::CustomGoals{};
        m_customGoals.path = path;
        m_customGoalsError = QString::fromUtf8(e.what());
        statusBar()->showMessage(QStringLiteral("Saved goals not loaded: %1").arg(m_customGoalsError), 30000);
    }
}

QStringList TrainerWindow::customGoalNames() const {
    QStringList names;
    for (int i = 0; i < m_goalBox->count(); ++i) {
        const QString id = m_goalBox->itemData(i).toString();
        if (isCustomGoalId(id)) names << customGoalName(id);
    }
    return names;
}

void TrainerWindow::refreshCustomGoalItems() {
    const QString current = m_goalBox->currentData().toString();
    const QSignalBlocker block(m_goalBox);
    // Drop the previous patient's entries (the heading and every saved goal).
    for (int i = m_goalBox->count() - 1; i >= 0; --i)
        if (isCustomGoalId(m_goalBox->itemData(i).toString()) ||
            m_goalBox->itemText(i) == QString::fromUtf8(kSavedGoalsHeading))
            m_goalBox->removeItem(i);
    if (!m_c.patient()) return;
    const auto goals = m_customGoals.forPatient(m_bank->cohort().config().name, m_c.patientId());
    if (goals.empty()) return;
    m_goalBox->addItem(QString::fromUtf8(kSavedGoalsHeading), QString());
    if (auto* model = qobject_cast<QStandardItemModel*>(m_goalBox->model())) model->item(m_goalBox->count() - 1)->setFlags(Qt::NoItemFlags);
    for (const auto* g : goals) {
        const QString name = QString::fromStdString(g->name);
        m_goalBox->addItem(g->hasPose() ? name : name + QStringLiteral(" (image, no pose)"), customGoalId(name));
        m_goalBox->setItemData(m_goalBox->count() - 1,
                               g->hasPose() ? QStringLiteral("Saved on %1").arg(QString::fromStdString(g->created))
                                            : QStringLiteral("Image from %1").arg(QString::fromStdString(g->source)),
                               Qt::ToolTipRole);
    }
    const int i = m_goalBox->findData(current);
    if (i >= 0) m_goalBox->setCurrentIndex(i);
}

QString TrainerWindow::customGoalsRefusal() const {
    if (!m_c.patient()) return QStringLiteral("No patient is loaded.");
    if (!m_customGoalsError.isEmpty()) return QStringLiteral("The saved goals file could not be read, so it is left as it is: %1").arg(m_customGoalsError);
    return {};
}

bool TrainerWindow::saveCurrentAsGoal(const QString& name, QString* error) {
    auto fail = [&](const QString& why) {
        if (error) *error = why;
        return false;
    };
    if (const QString refusal = customGoalsRefusal(); !refusal.isEmpty()) return fail(refusal);
    const std::string cohort = m_bank->cohort().config().name;
    try {
        m_bank->cohort().entry(m_c.patientId());
    } catch (const Error&) {
        return fail(QStringLiteral("Goals are saved on the cohort's patients; %1 was opened from a file.").arg(QString::fromStdString(m_c.patientId())));
    }
    curriculum::CustomGoal g;
    g.name = name.toStdString();
    g.cohort = cohort;
    g.patient = m_c.patientId();
    g.pose = m_c.state();
    try {
        const env::PatientContext& ctx = *m_c.patient();
        const cv::Mat image =
            ctx.simulator->renderBmode(ctx.kinematics->forward(m_c.state()).plane, curriculum::kBookmarkImagePx, curriculum::kBookmarkImagePx, 0);
        curriculum::addCustomGoal(m_customGoals, g, image);
    } catch (const std::exception& e) {
        return fail(QString::fromUtf8(e.what()));
    }
    refreshCustomGoalItems();
    statusBar()->showMessage(QStringLiteral("Saved goal \"%1\" (%2)").arg(name, QString::fromStdString(m_customGoals.path)), 10000);
    return true;
}

bool TrainerWindow::openGoalImage(const QString& path, QString* error) {
    auto fail = [&](const QString& why) {
        if (error) *error = why;
        return false;
    };
    if (const QString refusal = customGoalsRefusal(); !refusal.isEmpty()) return fail(refusal);
    curriculum::CustomGoal g;
    try {
        const cv::Mat image = curriculum::readGoalImage(path.toStdString());  // refuses before anything changes
        std::string base = QFileInfo(path).completeBaseName().left(int(curriculum::kMaxGoalNameChars) - 4).toStdString();
        if (base.empty()) base = "image";
        g.name = base;
        for (int n = 2; m_customGoals.find(g.name); ++n) g.name = base + " " + std::to_string(n);
        g.source = QFileInfo(path).absoluteFilePath().toStdString();
        g = curriculum::addCustomGoal(m_customGoals, g, image);
    } catch (const std::exception& e) {
        return fail(QString::fromUtf8(e.what()));
    }
    refreshCustomGoalItems();
    selectGoal(customGoalId(QString::fromStdString(g.name)));
    return true;
}

void TrainerWindow::selectCustomGoal(const QString& name) {
    const curriculum::CustomGoal* g = m_customGoals.find(name.toStdString());
    if (!g) {
        showError(QStringLiteral("Goal not found"), QStringLiteral("No saved goal is named \"%1\".").arg(name));
        return selectGoal(QString());
    }
    if (g->hasPose()) {
        showGoalPose(customGoalId(name), m_c.patient()->limits.clamp(*g->pose));
        return;
    }
    cv::Mat image;
    try {
        image = curriculum::readGoalImage(m_customGoals.imagePath(*g));
    } catch (const std::exception& e) {
        showError(QStringLiteral("Cannot use this goal image"), QString::fromUtf8(e.what()));
        return selectGoal(QString());
    }
    m_c.setImageGoal(customGoalId(name).toStdString(), image);
    m_anatomy->setGoal(std::nullopt);
    m_goalWatcher.waitForFinished();
    m_goal->setPlainImage(toQImage(image), QStringLiteral("no ground-truth pose"));
    updateErrors();
    requestGuidance();
}

} // namespace teesim::ui
