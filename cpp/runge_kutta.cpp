#include "runge_kutta.hpp"

#include <arkode/arkode_butcher_erk.h>

#include <map>
#include <mutex>
#include <stdexcept>
#include <string>

namespace clutchjudder {

namespace {

Tableau from_arkode(int id) {
  ARKodeButcherTable B = ARKodeButcherTable_LoadERK(static_cast<ARKODE_ERKTableID>(id));
  if (!B) throw std::runtime_error("unknown ARKODE explicit table " + std::to_string(id));
  Tableau t;
  if (B->stages > kMaxStages || !B->d) {
    ARKodeButcherTable_Free(B);
    throw std::runtime_error("ARKODE table " + std::to_string(id) + " is not an embedded pair of <= " +
                             std::to_string(kMaxStages) + " stages");
  }
  t.stages = B->stages;
  t.order = B->q;
  t.embedded_order = B->p;
  for (int i = 0; i < t.stages; ++i) {
    t.c[i] = B->c[i];
    t.b[i] = B->b[i];
    t.e[i] = B->b[i] - B->d[i];
    for (int j = 0; j < i; ++j) {
      t.a[i][j] = B->A[i][j];
      if (t.a[i][j] != 0.0) t.term[i][t.n_terms[i]++] = j;
    }
  }
  ARKodeButcherTable_Free(B);
  return t;
}

}  // namespace

const Tableau& explicit_tableau(int arkode_table_id) {
  // Loaded once per table and never freed: engagements on many threads share them read-only.
  static std::mutex lock;
  static std::map<int, Tableau> tables;
  std::lock_guard<std::mutex> guard(lock);
  auto it = tables.find(arkode_table_id);
  if (it == tables.end()) it = tables.emplace(arkode_table_id, from_arkode(arkode_table_id)).first;
  return it->second;
}

}  // namespace clutchjudder
