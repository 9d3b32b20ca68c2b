// Multibody residuals (implementation).
namespace locomo {}
