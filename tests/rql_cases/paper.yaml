# Every example of dissertation sections 6.6 and 6.7.1, verbatim, in the ASCII notation of
# DESIGN.md and in the paper's own Unicode notation (→, λ, the typographic quotes ‘…′ the
# PDF prints). One change: the PDF drops the underscore of `trajectory_parameters`.
graph: paper
cases:
  # -- Example 6.6.1 ------------------------------------------------------------------
  - name: 6.6.1 ascii
    program: "fetch(({name: 'Human'}) -> ['CanUse'] -> (v))"
    expect: ['@cup', '@mug', '@shoe']
  - name: 6.6.1 unicode (as printed)
    program: "fetch(({name : ‘Human′})→ [‘CanUse′]→ (v))"
    expect: ['@cup', '@mug', '@shoe']
  - name: 6.6.1 unicode quotes closed with a right single quotation mark (U+2019)
    program: "fetch(({name: ‘Human’}) → [‘CanUse’] → (v))"
    expect: ['@cup', '@mug', '@shoe']
  - name: 6.6.1 cypher style
    program: "fetch ({name: 'Human'})-[:CanUse]->(v)"
    expect: ['@cup', '@mug', '@shoe']
  - name: 6.6.1 without parentheses around the template
    program: "fetch ({name: 'Human'}) -> ['CanUse'] -> (v)"
    expect: ['@cup', '@mug', '@shoe']

  # -- Example 6.6.2 ------------------------------------------------------------------
  - name: 6.6.2 ascii
    program: |
      objects := fetch({name: 'Human'}) -> ['CanUse'] -> (v)
      affordances n := fetch({name: n}) -> ['HasAffordance'] -> (v)
      map(\u -> affordances u) objects
    expect: [['@drinking', '@grasping'], ['@drinking'], ['@wearing']]
  - name: 6.6.2 unicode (as printed)
    program: |
      objects := fetch({name : ‘Human′})→ [‘CanUse′]→ (v)
      affordances n := fetch({name : n})→ [‘HasAffordance′]→ (v)
      map(λu→ affordances u) objects
    expect: [['@drinking', '@grasping'], ['@drinking'], ['@wearing']]
  - name: 6.6.2 on one line with semicolons
    program: "objects := fetch({name: 'Human'}) -> ['CanUse'] -> (v); affordances n := fetch({name: n}) -> ['HasAffordance'] -> (v); map(\\u -> affordances u) objects"
    expect: [['@drinking', '@grasping'], ['@drinking'], ['@wearing']]
  - name: 6.6.2 map with the function name itself
    program: |
      objects := fetch({name: 'Human'}) -> ['CanUse'] -> (v)
      affordances n := fetch({name: n}) -> ['HasAffordance'] -> (v)
      map affordances objects
    expect: [['@drinking', '@grasping'], ['@drinking'], ['@wearing']]
  - name: 6.6.2 objects alone
    program: |
      objects := fetch({name: 'Human'}) -> ['CanUse'] -> (v)
      objects
    expect: ['@cup', '@mug', '@shoe']
  - name: 6.6.2 affordances of one object
    program: |
      affordances n := fetch({name: n}) -> ['HasAffordance'] -> (v)
      affordances 'cup'
    expect: ['@drinking', '@grasping']
  - name: 6.6.2 distinct affordances of everything usable
    program: |
      objects := fetch({name: 'Human'}) -> ['CanUse'] -> (v)
      affordances n := fetch({name: n}) -> ['HasAffordance'] -> (v)
      sort_by 'name' (distinct (flatten (map(\u -> affordances u) objects)))
    ordered: true
    expect: ['@drinking', '@grasping', '@wearing']

  # -- Section 6.7.1, path planning with trajectory parameters -------------------------
  - name: 6.7.1 ascii
    program: |
      attributes n := fetch({name: n}) -> ['HasAttribute'] -> (v)
      trajectories a := fetch({handle: a}) -> ['HasTrajectory'] -> (v)
      trajectory_parameters := map(λa → trajectories a) attributes 'egg'
    expect: [['@food_traj'], ['@fragile_traj']]  # by the attribute's handle
  - name: 6.7.1 unicode (as printed)
    program: |
      attributes n := fetch ({name : n})→ [‘HasAttribute′]→ (v)
      trajectories a := fetch ({handle : a})→ [‘HasTrajectory′]→ (v)
      trajectory_parameters := map(λa→ trajectories a) attributes ‘egg′
    expect: [['@food_traj'], ['@fragile_traj']]  # by the attribute's handle
  - name: 6.7.1 backslash lambdas
    program: |
      attributes n := fetch({name: n}) -> ['HasAttribute'] -> (v)
      trajectories a := fetch({handle: a}) -> ['HasTrajectory'] -> (v)
      trajectory_parameters := map(\a -> trajectories a) attributes 'egg'
    expect: [['@food_traj'], ['@fragile_traj']]  # by the attribute's handle
  - name: 6.7.1 the parameters the planner reads
    program: |
      attributes n := fetch({name: n}) -> ['HasAttribute'] -> (v)
      trajectories a := fetch({handle: a}) -> ['HasTrajectory'] -> (v)
      trajectory_parameters := map(λa → trajectories a) attributes 'egg'
      map (λt → t.props.weights) (flatten trajectory_parameters)
    expect: [[0.2, 0.5, 0.3], [0.7, 0.1, 0.2]]  # food's, then fragile's
  - name: 6.7.1 egg carton by parameter
    program: |
      attributes n := fetch({name: n}) -> ['HasAttribute'] -> (v)
      trajectories a := fetch({handle: a}) -> ['HasTrajectory'] -> (v)
      map(λa → trajectories a) attributes $object
    params: {object: egg carton}
    expect: [['@fragile_traj']]
  - name: 6.7.1 most believed parameters first
    program: |
      attributes n := fetch({name: n}) -> ['HasAttribute'] -> (v)
      trajectories a := fetch({handle: a}) -> ['HasTrajectory'] -> (v)
      rank (flatten (map(λa → trajectories a) attributes 'egg'))
    ordered: true
    expect: ['@fragile_traj', '@food_traj']
