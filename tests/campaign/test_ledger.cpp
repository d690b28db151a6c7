#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>

#include "granevo/campaign/evaluation.hpp"
#include "granevo/campaign/ledger.hpp"
#include "granevo/io/files.hpp"

using namespace granevo;
using namespace granevo::campaign;
namespace fs = std::filesystem;

TEST_CASE("the ledger keeps records across reopenings and refuses repeats", "[unit][campaign]") {
  const fs::path dir = fs::temp_directory_path() / "granevo_ledger_test";
  fs::remove_all(dir);
  {
    Ledger ledger(dir / "evaluations.jsonl");
    CHECK(ledger.records().empty());
    ledger.append({{"id", "a"}, {"value", 1.5}});
    ledger.append({{"id", "b"}, {"value", 2.5}});
    CHECK_THROWS_WITH(ledger.append({{"id", "a"}}), Catch::Contains("repeated"));
    CHECK_THROWS(ledger.append({{"value", 3}}));
  }
  {
    Ledger ledger(dir / "evaluations.jsonl");
    REQUIRE(ledger.records().size() == 2);
    REQUIRE(ledger.find("b"));
    CHECK((*ledger.find("b"))["value"] == 2.5);
    CHECK(ledger.find("c") == nullptr);
    CHECK(ledger.repaired_bytes() == 0);
  }
  // A kill in the middle of a write leaves a torn last line: it is dropped, the rest kept.
  {
    std::ofstream out(dir / "evaluations.jsonl", std::ios::app);
    out << "{\"id\": \"c\", \"val";
  }
  {
    Ledger ledger(dir / "evaluations.jsonl");
    CHECK(ledger.records().size() == 2);
    CHECK(ledger.repaired_bytes() == 16);
    ledger.append({{"id", "c"}, {"value", 3.5}});
  }
  CHECK(Ledger(dir / "evaluations.jsonl").records().size() == 3);
  // A corrupt line in the middle is an error naming the file and line, not silently skipped.
  io::write_text(dir / "bad.jsonl", "{\"id\": \"a\"}\nnot json\n{\"id\": \"b\"}\n");
  CHECK_THROWS_WITH(Ledger(dir / "bad.jsonl"), Catch::Contains("bad.jsonl:2"));
  fs::remove_all(dir);
}

TEST_CASE("tasks and results round-trip through JSON, callables never throw", "[unit][campaign]") {
  Task t{"g0001-c02-r0", 1, 2, 0, {0.5, -1.25}, 42};
  const Task back = task_from_json(nlohmann::json::parse(to_json(t).dump()));
  CHECK(back.id == t.id);
  CHECK(back.x == t.x);
  CHECK(back.seed == 42);
  CallableFitness f([](const std::vector<double>& x, std::uint64_t) {
    if (x[0] > 1) throw std::runtime_error("boom");
    return x[0] * x[0];
  });
  const auto ok = f.evaluate(t);
  CHECK(ok.ok);
  CHECK(ok.value == 0.25);
  t.x[0] = 2;
  const auto failed = f.evaluate(t);
  CHECK_FALSE(failed.ok);
  CHECK(failed.message == "boom");
  const auto r = task_result_from_json(to_json(failed));
  CHECK_FALSE(r.ok);
  CHECK(r.message == "boom");
}
