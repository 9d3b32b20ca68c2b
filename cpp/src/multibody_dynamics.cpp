// Multibody dynamics (implementation).
namespace locomo {}
