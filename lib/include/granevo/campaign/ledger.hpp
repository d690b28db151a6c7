#pragma once
/// The campaign's ledger, DIR/evaluations.jsonl, is the run service's append-only ledger
/// (granevo/runs/ledger.hpp); these names keep campaign code and its users unchanged.
///   campaign::Ledger ledger(dir / "evaluations.jsonl");
#include "granevo/runs/ledger.hpp"

namespace granevo::campaign {

using runs::Ledger;
using runs::read_ledger;

}  // namespace granevo::campaign
