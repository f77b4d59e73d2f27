# "Rank the paths from the human to the cup in the order of relevance" (section 6.6).
# A path's belief is the product of its edge beliefs.
graph: human_cup
cases:
  - name: rank the ways a human can use a cup (any direction)
    program: "rank (fetch ({name: 'human'}) -[*1..3]- ({name: 'cup'}))"
    ordered: true
    expect:
      - {path: human -CanUse-> mug -SimilarTo-> cup, belief: 0.72}
      - {path: human -CanPerformAction-> drinking <-HasAffordance- cup, belief: 0.63}
      - {path: human -CanUse-> cup, belief: 0.5}
      - {path: human -CanUse-> kettle -HasAffordance-> pouring <-HasAffordance- cup, belief: 0.378}
      - {path: human -CanPerformAction-> pouring <-HasAffordance- cup, belief: 0.24}
  - name: rank with sort_by belief, descending by key
    program: "map belief (sort_by (λp → -(belief p)) (fetch ({name: 'human'}) -[*1..3]- ({name: 'cup'})))"
    ordered: true
    expect: [0.72, 0.63, 0.5, 0.378, 0.24]
  - name: top two ways
    program: "map (λp → map name (nodes p)) (take 2 (rank (fetch ({name: 'human'}) -[*1..3]- ({name: 'cup'}))))"
    ordered: true
    expect: [[human, mug, cup], [human, drinking, cup]]
  - name: directed paths only
    program: "rank (fetch ({name: 'human'}) -[*1..3]-> ({name: 'cup'}))"
    ordered: true
    expect:
      - {path: human -CanUse-> mug -SimilarTo-> cup, belief: 0.72}
      - {path: human -CanUse-> cup, belief: 0.5}
  - name: backward paths from the cup
    program: "rank (fetch ({name: 'cup'}) <-[*1..2]- ({name: 'human'}))"
    ordered: true
    expect:
      - {path: cup <-SimilarTo- mug <-CanUse- human, belief: 0.72}
      - {path: cup <-CanUse- human, belief: 0.5}
  - name: named path and its length
    program: "map (λr → [r.p.length, r.x.name]) (fetch p = ({name: 'human'}) -[*2]-> (x {name: 'cup'}))"
    expect: [[2, cup]]
  - name: path variable on a variable-length edge
    program: "map (λr → [length r.e, r.v.name]) (fetch ({name: 'human'}) -[e:CanUse|SimilarTo*1..2]-> (v {name: 'cup'}))"
    expect: [[1, cup], [2, cup]]
  - name: path accessors
    program: |
      best := take 1 (rank (fetch ({name: 'human'}) -[*1..3]- ({name: 'cup'})))
      map (λp → [length p, map type (edges p), (p.start).name, p.end.name, map handle p.nodes]) best
    expect: [[2, [CanUse, SimilarTo], human, cup, [human, mug, cup]]]
  - name: paths through a type constraint
    program: "count (fetch ({name: 'human'}) -[*1..3]- (:Activity) -[*1]- ({name: 'cup'}))"
    expect: 3
  - name: zero-length paths are the start node
    program: "map (λp → [p.length, p.belief]) (fetch ({name: 'cup'}) -[*0..0]- ())"
    expect: [[0, 1.0]]
  - name: at most one hop with *..1
    program: "count (fetch ({name: 'human'}) -[*..1]-> ())"
    expect: 5
  - name: unbounded star stops at the maximum path length
    program: "count (fetch ({name: 'human'}) -[*]-> ())"
    limits: {max_path_length: 2}
    expect: 10
  - name: the edges of each match are distinct (no edge walked twice)
    program: "count (fetch ({name: 'mug'}) -[*2]- ({name: 'mug'}))"
    expect: 0
  - name: a cycle through a repeated variable
    program: "fetch (x {name: 'human'}) -[:CanUse]-> (m) -[:SimilarTo]-> () <-[:CanUse]- (x)"
    expect: [{x: '@human', m: '@mug'}]
  # -- the answer order of a fetch (docs/rql.md): anchor handle, then each step's edges by
  #    key (type, src, dst), a path before its extensions; the same on every backend
  - name: paths come in walk order, a path before its extensions
    program: "fetch ({name: 'human'}) -[*1..2]-> ()"
    expect:
      - {path: human -CanPerformAction-> drinking, belief: 0.9}
      - {path: human -CanPerformAction-> pouring, belief: 0.4}
      - {path: human -CanUse-> cup, belief: 0.5}
      - {path: human -CanUse-> cup -HasAffordance-> drinking, belief: 0.35}
      - {path: human -CanUse-> cup -HasAffordance-> pouring, belief: 0.3}
      - {path: human -CanUse-> cup -HasLocation-> table, belief: 0.45}
      - {path: human -CanUse-> kettle, belief: 0.7}
      - {path: human -CanUse-> kettle -HasAffordance-> pouring, belief: 0.63}
      - {path: human -CanUse-> mug, belief: 0.9}
      - {path: human -CanUse-> mug -SimilarTo-> cup, belief: 0.72}
  - name: a cut keeps the first paths in that order
    program: "fetch ({name: 'human'}) -[*1..2]-> ()"
    limits: {limit: 3}
    truncated: true
    reason: result limit of 3 values
    expect:
      - {path: human -CanPerformAction-> drinking, belief: 0.9}
      - {path: human -CanPerformAction-> pouring, belief: 0.4}
      - {path: human -CanUse-> cup, belief: 0.5}
  - name: a zero-hop path is the node alone
    program: "fetch ({name: 'cup'}) -[*0..0]- ()"
    expect: [{path: cup, belief: 1.0}]
  - name: zero hops then one, backwards
    program: "fetch ({name: 'cup'}) -[*0..1]- (x) <-[:CanUse]- (h)"
    expect: [{x: '@cup', h: '@human'}, {x: '@mug', h: '@human'}]
