"""Pictures: plan figures and animations, and the figures of experiments."""

from .plans import animate_plan, plan_figure, plot_plan, plot_plans, save_plan_figure

__all__ = ["plot_plan", "plan_figure", "save_plan_figure", "plot_plans", "animate_plan"]
