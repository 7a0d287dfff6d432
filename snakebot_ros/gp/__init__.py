"""Controller expressions: grammar, representation and evaluation of the evolved GP trees."""
from snakebot_ros.gp.evaluate import GaitProgram, clip_command, evaluate_tree
from snakebot_ros.gp.tree import (
    FUNCTIONS,
    MAX_DEPTH,
    MAX_NODES,
    TERMINALS,
    WALL_TERMINALS,
    GenomeError,
    Node,
    Tree,
    arity,
    depth,
    parse,
    size,
    subtree_end,
    to_sexpr,
    uses,
    validate,
)

__all__ = [
    'FUNCTIONS', 'MAX_DEPTH', 'MAX_NODES', 'TERMINALS', 'GaitProgram', 'GenomeError', 'Node',
    'Tree', 'WALL_TERMINALS', 'arity', 'clip_command', 'depth', 'evaluate_tree', 'parse',
    'size', 'subtree_end', 'to_sexpr', 'uses', 'validate',
]
