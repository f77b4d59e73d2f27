# Every error kind, with its position (line, column), caret excerpt, what was expected
# and a hint: syntax, analysis, type (static and at run time), limit, not found.
# (Store errors need a failing store: tests/test_rql_errors.py.)
graph: small
cases:
  # -- syntax ---------------------------------------------------------------------------
  - name: syntax, unclosed edge bracket
    program: "fetch (a) -> ['CanUse' -> (b)"
    error:
      kind: syntax
      line: 1
      column: 24
      message: "unexpected '->'"
      expected: ["']'", "','", "'|'"]
      excerpt: |
        fetch (a) -> ['CanUse' -> (b)
                               ^^
  - name: syntax, on a later line
    program: |
      objects := fetch({name: 'Human'}) -> ['CanUse'] -> (v)
      map(\u -> affordances u objects
    error: {kind: syntax, line: 2, column: 32, message: unexpected end of program,
            expected: ["')'"], hint: "'(' at line 2, column 4 is not closed"}
  - name: syntax, C-style call
    program: "take(2, [1])"
    error: {kind: syntax, line: 1, column: 7, hint: juxtaposition, expected: ["')'"]}
  - name: syntax, = instead of :=
    program: "x = 3"
    error: {kind: syntax, line: 1, column: 3, expected: ["':='"], hint: "use ':='"}
  - name: syntax, unterminated string
    program: "fetch ({name: 'Human}) -> (v)"
    error: {kind: syntax, line: 1, column: 15, message: unterminated string}
  - name: syntax, stray character
    program: "count @ 3"
    error:
      kind: syntax
      line: 1
      column: 7
      message: "unexpected character '@'"
      excerpt: |
        count @ 3
              ^
  - name: syntax, an edge pointing both ways
    program: "fetch (a) -[e]<- (b) -> [x] <- (c)"
    error: {kind: syntax, line: 1, column: 22, message: cannot point both ways}
  - name: syntax, bad left side of a definition
    program: "(f x) := 3"
    error: {kind: syntax, line: 1, column: 1, message: "left side of ':='"}
  - name: syntax, fractional path length
    program: "fetch (a) -[*1.5]-> (b)"
    error: {kind: syntax, line: 1, column: 14, message: whole number}
  - name: syntax, empty program
    program: "# nothing here\n"
    error: {kind: syntax, message: empty program}
  - name: syntax, map literals do not exist
    program: "map (λp → {place: p.name}) (fetch (p))"
    error: {kind: syntax, line: 1, column: 11}
  # -- analysis ---------------------------------------------------------------------------
  - name: analysis, unknown name with a suggestion
    program: |
      objects := fetch ({handle: 'a'}) -> (v)
      count objetcs
    error:
      kind: analysis
      line: 2
      column: 7
      message: "unknown name 'objetcs'"
      hint: "did you mean 'objects'?"
      excerpt: |
        count objetcs
              ^^^^^^^
  - name: analysis, unknown edge type with the closest registered one
    program: "fetch ({name: 'Human'}) -> ['CanUs'] -> (v)"
    error:
      kind: analysis
      line: 1
      column: 29
      message: "unknown edge type 'CanUs'"
      expected: ["'CanUse'"]
      hint: "did you mean 'CanUse'?"
      excerpt: |
        fetch ({name: 'Human'}) -> ['CanUs'] -> (v)
                                    ^^^^^^^
  - name: analysis, unknown edge type in Cypher notation
    program: "fetch (a) -[:HasAffordence]-> (b)"
    error: {kind: analysis, line: 1, column: 14, hint: "did you mean 'HasAffordance'?"}
  - name: analysis, snake_case edge type
    program: "fetch (a) -[:can_use]-> (b)"
    error: {kind: analysis, line: 1, column: 14, hint: "did you mean 'CanUse'?"}
  - name: analysis, used before its definition
    program: |
      count xs
      xs := [1]
    error: {kind: analysis, line: 1, column: 7, message: used before its definition at line 2}
  - name: analysis, a built-in cannot be redefined
    program: "count := 3\ncount"
    error: {kind: analysis, line: 1, column: 1, message: "'count' is a built-in"}
  - name: analysis, defined twice
    program: "x := 1\nx := 2\nx"
    error: {kind: analysis, line: 2, column: 1, message: already defined at line 1}
  - name: analysis, repeated parameter
    program: "f x x := x\nf 1 2"
    error: {kind: analysis, line: 1, column: 5, message: "parameter 'x' of 'f' is repeated"}
  - name: analysis, no recursion
    program: "f x := f x\nf 1"
    error: {kind: analysis, line: 1, column: 8, message: cannot be recursive}
  - name: analysis, the program ends with a function definition
    program: "affordances n := fetch ({name: n}) -> ['HasAffordance'] -> (v)"
    error: {kind: analysis, line: 1, column: 1, message: has no answer, hint: "affordances ..."}
  - name: analysis, an edge variable named like an edge type
    program: "fetch ({name: 'Human'}) -> [CanUse] -> (v)"
    error: {kind: analysis, line: 1, column: 29, expected: ["['CanUse']"]}
  - name: analysis, an edge variable already bound
    program: "e := 1\nfetch (a) -[e]-> (b)"
    error: {kind: analysis, line: 2, column: 13, message: "edge variable 'e' is already bound"}
  - name: analysis, a predicate cannot use the template's own variables
    program: "fetch (a) -> (b {name: a})"
    error: {kind: analysis, line: 1, column: 24, message: "variable of this template"}
  - name: analysis, a property given twice
    program: "fetch ({name: 'x', name: 'y'})"
    error: {kind: analysis, line: 1, column: 20, message: "property 'name' is given twice"}
  - name: analysis, an empty path length range
    program: "fetch (a) -[*3..1]-> (b)"
    error: {kind: analysis, line: 1, column: 11, message: "range 3..1 is empty"}
  - name: analysis, a parameter that is not passed
    program: "fetch ({name: $who}) -> (v)"
    error: {kind: analysis, line: 1, column: 15, message: "parameter $who is not bound",
            hint: "--param who="}
  # -- types, found statically ----------------------------------------------------------------
  - name: type, a field of a list
    program: "(fetch (n)).name"
    error: {kind: type, line: 1, column: 1, message: "has no field 'name'", hint: "map (λx → x.name)"}
  - name: type, a list where one value is needed (the paper's functions misused)
    program: |
      objects := fetch({name: 'Human'}) -> ['CanUse'] -> (v)
      affordances n := fetch({name: n}) -> ['HasAffordance'] -> (v)
      affordances objects
    error:
      kind: type
      line: 3
      column: 1
      message: "in this call of 'affordances' (n is a list of nodes)"
      hint: "map (λx → affordances x)"
  - name: type, too many arguments
    program: "count [1] [2]"
    error: {kind: type, line: 1, column: 1, message: "'count' takes 1 argument but is given 2"}
  - name: type, a list expected
    program: "count 3"
    error: {kind: type, line: 1, column: 7, message: "'count' expects a list here, not a number"}
  - name: type, a function expected
    program: "map 3 [1]"
    error: {kind: type, line: 1, column: 5, expected: [a function]}
  - name: type, a missing record field
    program: "map (λr → r.w) (fetch (a {handle: 'a'}) -[e]-> (b))"
    error: {kind: type, line: 1, column: 11, message: "record has no field 'w'",
            expected: ["'a'", "'e'", "'b'"]}
  - name: type, the answer is a function
    program: "take 2"
    error: {kind: type, line: 1, column: 1, message: the answer is a function}
  - name: type, adding a number and a string
    program: "1 + 'a'"
    error: {kind: type, line: 1, column: 1, message: cannot add a number and a string}
  - name: type, a bound value that is not a node anchors nothing
    program: "x := 'a'\nfetch (x) -> ()"
    error: {kind: type, line: 2, column: 8, hint: "({handle: x})"}
  - name: type, an accessor on a list
    program: "name (fetch (n))"
    error: {kind: type, line: 1, column: 7, hint: map name xs}
  # -- types, found at run time ---------------------------------------------------------------
  - name: type at run time, arithmetic on a parameter
    program: "$x + 1"
    params: {x: a}
    error: {kind: type, line: 1, column: 1, message: "'+' needs numbers, not the string 'a'"}
  - name: type at run time, take of a string
    program: "take $n [1]"
    params: {n: two}
    error: {kind: type, line: 1, column: 1, message: "'take' expects a whole number"}
  - name: type at run time, division by zero
    program: "map (λx → 1 / x) [1, 0]"
    error: {kind: type, line: 1, column: 11, message: division by zero}
  - name: type at run time, a list in a predicate
    program: "f n := fetch ({name: n})\nf $names"
    params: {names: [a, b]}
    error: {kind: type, line: 1, column: 22, message: "the predicate 'name' needs one value, but gets a list of 2 values"}
  - name: type at run time, ordering mixed kinds
    program: "sort_by (λx → x) [1, 'a']"
    error: {kind: type, line: 1, column: 1, message: cannot order}
  # -- not found ----------------------------------------------------------------------------------
  - name: not found, a handle that does not exist
    program: "node 'mug.n.04'"
    error: {kind: not_found, line: 1, column: 1, message: "no node has the handle 'mug.n.04'"}
  - name: syntax, comparisons do not chain
    program: "1 < 2 < 3"
    error: {kind: syntax, line: 1, column: 7, message: comparisons do not chain, hint: "'and'"}
  - name: syntax, not needs parentheses after a comparison
    program: "true == not false"
    error: {kind: syntax, line: 1, column: 9, hint: "(not x)"}
  # -- edge conditions get the checks node predicates get ------------------------------------
  - name: analysis, an edge condition on a variable of the template
    program: "fetch (a) -[:HasPart {k: a}]-> (b)"
    error: {kind: analysis, line: 1, column: 26, message: "'a' is a variable of this template",
            hint: "filter the matches afterwards"}
  - name: analysis, an edge condition given twice
    program: "fetch (a) -[:HasPart {k: 1, k: 2}]-> (b)"
    error: {kind: analysis, line: 1, column: 29, message: "property 'k' is given twice"}
  - name: type at analysis, a list in an edge condition
    program: "fetch (a) -[:HasPart {k: [1, 2]}]-> (b)"
    error: {kind: type, line: 1, column: 26, message: "the predicate 'k' needs one value, but gets a list of numbers",
            hint: map over the list}
  - name: type at run time, a list in an edge condition
    program: "fetch (a) -[:HasPart {k: $ks}]-> (b)"
    params: {ks: [1, 2]}
    error: {kind: type, line: 1, column: 26, message: "the predicate 'k' needs one value, but gets a list of 2 values",
            hint: map over the list}
