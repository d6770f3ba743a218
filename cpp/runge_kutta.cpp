#include "runge_kutta.hpp"

#include <arkode/arkode_butcher_dirk.h>
#include <arkode/arkode_butcher_erk.h>

#include <map>
#include <mutex>
#include <stdexcept>
#include <string>

namespace clutchjudder {

namespace {

Tableau from_arkode(int id, bool implicit) {
  ARKodeButcherTable B = implicit ? ARKodeButcherTable_LoadDIRK(static_cast<ARKODE_DIRKTableID>(id))
                                  : ARKodeButcherTable_LoadERK(static_cast<ARKODE_ERKTableID>(id));
  if (!B) throw std::runtime_error("unknown ARKODE table " + std::to_string(id));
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
    t.diagonal[i] = B->A[i][i];
    for (int j = i + 1; j < t.stages; ++j) {
      if (B->A[i][j] != 0.0) {
        ARKodeButcherTable_Free(B);
        throw std::runtime_error("ARKODE table " + std::to_string(id) + " is not lower triangular");
      }
    }
  }
  ARKodeButcherTable_Free(B);
  return t;
}

}  // namespace

namespace {

// Loaded once per table and never freed: engagements on many threads share them read-only.
const Tableau& cached(int id, bool implicit) {
  static std::mutex lock;
  static std::map<std::pair<int, bool>, Tableau> tables;
  std::lock_guard<std::mutex> guard(lock);
  const auto key = std::make_pair(id, implicit);
  auto it = tables.find(key);
  if (it == tables.end()) it = tables.emplace(key, from_arkode(id, implicit)).first;
  return it->second;
}

}  // namespace

const Tableau& explicit_tableau(int arkode_table_id) { return cached(arkode_table_id, false); }
const Tableau& implicit_tableau(int arkode_table_id) { return cached(arkode_table_id, true); }

}  // namespace clutchjudder
