// Lint Cypher statements with Neo4j's own parser and semantic checker.
// stdin: JSON [{"text": "...", "params": ["p0", ...]}, ...]
// stdout: JSON [[{"message", "severity"}, ...], ...] (severity 1 = error), one list per statement.
// The statements are checked as one script (';'-separated: the checker's set-up cost is paid
// once) and each diagnostic is given back to the statement it points into.
import { lintCypherQuery } from '@neo4j-cypher/language-support';
import { readFileSync } from 'fs';

const queries = JSON.parse(readFileSync(0, 'utf8'));
const parameters = Object.fromEntries(queries.flatMap(({ params }) => params.map((p) => [p, null])));
const starts = [];
let script = '';
for (const { text } of queries) {
  starts.push(script.length);
  script += text + ';\n';
}
const out = queries.map(() => []);
for (const d of lintCypherQuery(script, { parameters }).diagnostics) {
  let i = starts.length - 1;
  while (i > 0 && starts[i] > d.offsets.start) i--;
  out[i].push({ message: d.message, severity: d.severity });
}
process.stdout.write(JSON.stringify(out));
