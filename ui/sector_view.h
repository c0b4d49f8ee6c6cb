#pragma once
// Shows a TEE sector image the way TEE machines do: the image, a depth scale in centimetres
// along the sector's edge and the omniplane angle as a dial with its value.

#include <QImage>
#include <QWidget>

namespace teesim::ui {

class SectorView : public QWidget {
    Q_OBJECT
public:
    explicit SectorView(const QString& title, QWidget* parent = nullptr);
    // The image, its scale (mm per image pixel, depth of the sector) and the omniplane angle.
    void setImage(const QImage& image, double mmPerPixel, double depthMm, double omniplaneDeg);
    void setMessage(const QString& message);
    const QImage& image() const { return m_image; }
    QSize sizeHint() const override { return {420, 340}; }

protected:
    void paintEvent(QPaintEvent*) override;

private:
    QString m_title, m_message;
    QImage m_image;
    double m_mmPerPixel = 1, m_depthMm = 140, m_omniplaneDeg = 0;
};

} // namespace teesim::ui
