# Programs, expressions and templates: everything item 1 of the issue lists.
graph: small
cases:
  # -- programs -----------------------------------------------------------------------
  - name: definitions, comments and blank lines
    program: |
      # what alpha is a kind of

      kinds := fetch ({handle: 'a'}) -> ['IsTypeOf'] -> (k)   # one hop
      map name kinds
    expect: [beta]
  - name: semicolons separate statements
    program: "x := 1; y := 2; x + y"
    expect: 3
  - name: the last definition is the answer
    program: "x := 40; y := x + 2"
    expect: 42
  - name: a function of two parameters
    program: |
      add x y := x + y
      add 1 2
    expect: 3
  - name: a lambda of two parameters applied directly
    program: "(λx y → x * 10 + y) 4 2"
    expect: 42
  - name: a backslash lambda of two parameters
    program: "(\\x y -> x - y) 10 3"
    expect: 7
  - name: functions passed to functions (arity-directed)
    program: |
      compose f g x := f (g x)
      compose count flatten [[1], [2, 3]]
    expect: 3
  - name: a value defined as a lambda has its arity
    program: |
      double := λx → x * 2
      [double 3, map double [1, 2]]
    ordered: true
    expect: [6, [2, 4]]
  - name: partial application of a definition
    program: |
      add x y := x + y
      map (add 10) [1, 2]
    ordered: true
    expect: [11, 12]
  - name: a template continued on the next lines
    program: |
      fetch ({handle: 'a'})
        -> ['IsTypeOf'] -> (b)
        -> ['IsTypeOf'] -> (c)
    expect: [{b: '@b', c: '@c'}]
  - name: an indented line continues the statement above it
    program: |
      map (λn → n.name)
          (fetch (n:Concept))
    expect: [alpha, beta, gamma]
  - name: a line at the statement's column starts a new statement
    program: |
      map (λn → n.name) [node 'a']
      count [1, 2]
    expect: 2
  - name: newlines inside parentheses are ignored
    program: |
      map (λn →
             n.name)
          (fetch (n:Concept))
    expect: [alpha, beta, gamma]
  # -- expressions ----------------------------------------------------------------------
  - name: literals
    program: "[1, 2.5, 'single', \"double\", true, false, null, [], 'it\\'s']"
    ordered: true
    expect: [1, 2.5, single, double, true, false, null, [], "it's"]
  - name: arithmetic and precedence
    program: "[1 + 2 * 3 - 4 / 2, 7 % 3, -(2 + 3), 2 * -3]"
    ordered: true
    expect: [5.0, 1, -5, -6]
  - name: strings and lists concatenate
    program: "['ro' + 'bot', [1] + [2, 3]]"
    ordered: true
    expect: [robot, [1, 2, 3]]
  - name: comparisons
    program: "[1 < 2, 2 <= 2, 3 > 4, 'a' >= 'b', 1 == 1.0, 1 != 2, 'x' == 'x', null == null, 1 == true]"
    ordered: true
    expect: [true, true, false, false, true, true, true, true, false]
  - name: boolean logic
    program: "[true and false, true or false, not true, not null, 1 < 2 and 2 < 3 or false]"
    ordered: true
    expect: [false, true, false, true, true]
  - name: in and not in
    program: "[2 in [1, 2], 'bo' in 'robot', 3 not in [1, 2], 'x' in null]"
    ordered: true
    expect: [true, true, true, false]
  - name: nodes compare by identity
    program: "[node 'a' == node 'a', node 'a' == node 'b', node 'a' in fetch (n:Concept)]"
    ordered: true
    expect: [true, false, true]
  - name: property access
    program: "[(node 'a').name, (node 'e').props.color, (node 'a').belief]"
    ordered: true
    expect: [alpha, red, 0.9]
  - name: parameters of every kind
    program: "[$s, $n, $b, $xs, $nothing]"
    params: {s: text, n: 3, b: true, xs: [1, 2], nothing: null}
    ordered: true
    expect: [text, 3, true, [1, 2], null]
  # -- templates --------------------------------------------------------------------------
  - name: a single node by name returns the nodes (name is ambiguous)
    program: "fetch ({name: 'alpha'})"
    expect: ['@a', '@f']
  - name: a single node variable
    program: "fetch (n {name: 'alpha'})"
    expect: ['@a', '@f']
  - name: a node type
    program: "fetch (n:Word)"
    expect: ['@d', '@e', '@f']
  - name: a node type as a quoted label and as a predicate
    program: "[count (fetch (:'Word')), count (fetch ({type: 'Word'}))]"
    ordered: true
    expect: [3, 3]
  - name: a type and a name together
    program: "fetch (n:Word {name: 'alpha'})"
    expect: ['@f']
  - name: a props predicate
    program: "fetch (n {color: 'red', size: 3})"
    expect: ['@e']
  - name: a bound node stands for its property value
    program: "fetch (x {name: node 'f'})"
    expect: ['@a', '@f']
  - name: a parameter in a predicate
    program: "fetch ({handle: $h}) -> (x)"
    params: {h: d}
    expect: ['@e']
  - name: an edge type set, three spellings
    program: |
      [count (fetch ({handle: 'a'}) -> ['HasPart', 'IsTypeOf'] -> ()),
       count (fetch ({handle: 'a'}) -[:HasPart|IsTypeOf]-> ()),
       count (fetch ({handle: 'a'}) -['HasPart' | 'IsTypeOf']-> ())]
    ordered: true
    expect: [3, 3, 3]
  - name: any edge type
    program: "count (fetch ({handle: 'a'}) -> ())"
    expect: 3
  - name: a backward edge, both notations
    program: "[fetch ({handle: 'a'}) <- (x), fetch ({handle: 'a'}) <-[:IsSynonymOf]- (x), fetch ({handle: 'a'}) <- ['IsSynonymOf'] <- (x)]"
    ordered: true
    expect: [['@f'], ['@f'], ['@f']]
  - name: unicode arrows backward
    program: "fetch ({handle: 'a'}) ← [‘IsSynonymOf′] ← (x)"
    expect: ['@f']
  - name: an undirected edge
    program: "fetch ({handle: 'd'}) - (x)"
    expect: ['@a', '@e', '@e']
  - name: an undirected edge with a bracket, and <-->
    program: "[count (fetch ({handle: 'd'}) -[:SimilarTo]- ()), count (fetch ({handle: 'd'}) <--> ())]"
    ordered: true
    expect: [2, 3]
  - name: a self-loop is one edge in either direction
    program: "[count (fetch ({handle: 'c'}) - ()), count (fetch ({handle: 'c'}) -> ()), count (fetch ({handle: 'c'}) <- ())]"
    ordered: true
    expect: [2, 1, 2]
  - name: an edge variable gives edges
    program: "fetch ({handle: 'a'}) -[r:HasPart]-> ()"
    expect: ['a -HasPart-> d', 'a -HasPart-> e']
  - name: several variables give records
    program: "fetch (x {handle: 'a'}) -[r:HasPart]-> (y)"
    expect: [{x: '@a', r: 'a -HasPart-> d', y: '@d'}, {x: '@a', r: 'a -HasPart-> e', y: '@e'}]
  - name: no variables give paths
    program: "fetch () -[:IsSynonymOf]-> ()"
    expect: [{path: f -IsSynonymOf-> a, belief: 0.95}]
  - name: a node bound by a lambda anchors the template
    program: "map (λn → count (fetch (n) -> ())) (sort_by 'handle' (fetch (n:Concept)))"
    ordered: true
    expect: [3, 1, 1]
  - name: the anchor can be on the right
    program: "fetch (x) -[:IsTypeOf]-> (y) -[:IsTypeOf]-> ({handle: 'c'})"
    expect: [{x: '@a', y: '@b'}]
  - name: edges are matched as in the graph, not reversed
    program: "fetch ({handle: 'b'}) -[:IsTypeOf]-> (x)"
    expect: ['@c']
  - name: nothing matches an unknown handle
    program: "fetch ({handle: 'no.such.node'}) -> (x)"
    expect: []
  - name: a predicate of the wrong type matches nothing
    program: "[fetch ({name: 3}), fetch ({handle: true}) -> ()]"
    ordered: true
    expect: [[], []]
  # -- edge conditions (the original PlanIt feeds kept their parameters' kind on the edge)
  - name: an edge property filter
    graph:
      nodes: [[driver, driver], [p1, p1, Parameters], [p2, p2, Parameters], [p3, p3, Parameters]]
      edges:
        - {src: driver, type: HasParameters, dst: p1, props: {paramtype: pi}}
        - {src: driver, type: HasParameters, dst: p2, props: {paramtype: theta}}
        - {src: driver, type: HasParameters, dst: p3, belief: 0.9, props: {paramtype: pi}}
    program: "fetch ({name: 'driver'}) -[:HasParameters {paramtype: 'pi'}]-> (v)"
    expect: ['@p1', '@p3']
  - name: edge conditions in paper style, with a parameter and the belief field
    graph:
      nodes: [[driver, driver], [p1, p1, Parameters], [p3, p3, Parameters]]
      edges:
        - {src: driver, type: HasParameters, dst: p1, props: {paramtype: pi}}
        - {src: driver, type: HasParameters, dst: p3, belief: 0.9, props: {paramtype: pi}}
    program: "fetch ({name: 'driver'}) -> ['HasParameters' {paramtype: $t, belief: 0.9}] -> (v)"
    params: {t: pi}
    expect: ['@p3']
  - name: an edge condition holds for every edge of a variable-length segment
    graph:
      nodes: [[a, a], [b, b], [c, c]]
      edges:
        - {src: a, type: HasPart, dst: b, props: {k: 1}}
        - {src: b, type: HasPart, dst: c, props: {k: 2}}
    program: "map (λp → map handle (nodes p)) (fetch ({name: 'a'}) -[s*1..2 {k: 1}]-> ())"
    expect: [[a, b]]
